"""A minimal JSON-RPC client for `amp-run lsp` over stdio, speaking as an editor does: what the tests and
benchmarks/lsp_latency.py use, and a way to try the server without an editor."""

from __future__ import annotations

import json
import queue
import subprocess
import sys
import threading
from pathlib import Path
from typing import Optional


class Client:
    def __init__(self):
        command = [sys.executable, "-c", "from amp_dsl.cli import main; main()", "lsp"]
        self.process = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        self.messages: queue.Queue = queue.Queue()
        self._next_id = 0
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        stream = self.process.stdout
        while True:
            length = None
            while True:
                line = stream.readline()
                if not line:
                    return
                if line in (b"\r\n", b"\n"):
                    break
                name, _, value = line.decode().partition(":")
                if name.lower() == "content-length":
                    length = int(value)
            self.messages.put(json.loads(stream.read(length)))

    def send(self, method: str, params: Optional[dict] = None, request: bool = False) -> Optional[int]:
        message = {"jsonrpc": "2.0", "method": method, "params": params or {}}
        if request:
            self._next_id += 1
            message["id"] = self._next_id
        body = json.dumps(message).encode()
        self.process.stdin.write(b"Content-Length: %d\r\n\r\n" % len(body) + body)
        self.process.stdin.flush()
        return message.get("id")

    def wait_for(self, match, timeout: float = 30.0) -> dict:
        while True:
            message = self.messages.get(timeout=timeout)
            if match(message):
                return message

    def request(self, method: str, params: dict) -> object:
        number = self.send(method, params, request=True)
        reply = self.wait_for(lambda m: m.get("id") == number)
        assert "error" not in reply, reply
        return reply["result"]

    def initialize(self) -> dict:
        result = self.request("initialize", {"processId": None, "rootUri": None, "capabilities": {}})
        self.send("initialized")
        return result

    def open(self, path: Path, text: str, version: int = 1) -> dict:
        self.send("textDocument/didOpen", {"textDocument": {"uri": path.absolute().as_uri(), "languageId": "mpnet",
                                                            "version": version, "text": text}})
        return self.diagnostics(path, version)

    def change(self, path: Path, text: str, version: int) -> dict:
        self.send("textDocument/didChange", {"textDocument": {"uri": path.absolute().as_uri(), "version": version},
                                             "contentChanges": [{"text": text}]})
        return self.diagnostics(path, version)

    def diagnostics(self, path: Path, version: int) -> dict:
        uri = path.absolute().as_uri()
        return self.wait_for(lambda m: m.get("method") == "textDocument/publishDiagnostics"
                             and m["params"]["uri"] == uri and m["params"].get("version") == version)["params"]

    def at(self, method: str, path: Path, line: int, character: int, **extra) -> object:
        return self.request(method, {"textDocument": {"uri": path.absolute().as_uri()},
                                     "position": {"line": line, "character": character}, **extra})

    def close(self) -> int:
        self.request("shutdown", {})
        self.send("exit")
        return self.process.wait(timeout=10)
