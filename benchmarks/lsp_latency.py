"""How long the language server takes from a typo to its diagnostic, on a 100-primitive file.

Opens tests/lsp/hundred_primitives.mpnet in `amp-run lsp` over stdio, then sends `--changes` edits,
each misspelling the param read by a different primitive (and the next one restoring it), 50 ms
after the last diagnostics as a typist makes them, and times each from sending
`didChange` to receiving its `publishDiagnostics`. Then sends `--burst` edits at once, as a paste or
a replayed undo does, and times the last one's diagnostics and counts the checks published.

    python benchmarks/lsp_latency.py --changes 40 --burst 50
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from amp_dsl.lsp.client import Client

FILE = Path(__file__).parents[1] / "tests" / "lsp" / "hundred_primitives.mpnet"
PAUSE_S = 0.05  # between edits: faster than anyone types, slow enough that no edit waits for a check


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--changes", type=int, default=40)
    parser.add_argument("--burst", type=int, default=50)
    args = parser.parse_args()
    text = FILE.read_text()
    client = Client()
    client.initialize()
    client.open(FILE, text)
    typo_s, clean_s = [], []
    for k in range(args.changes):
        step = k % 100
        typo = text.replace(f"contact + {step / 10:g} N -> ", f"contcat + {step / 10:g} N -> ", 1)
        time.sleep(PAUSE_S)
        start = time.perf_counter()
        (found,) = client.change(FILE, typo, 2 * k + 2)["diagnostics"]
        typo_s.append(time.perf_counter() - start)
        assert found["code"] == "E011"
        time.sleep(PAUSE_S)
        start = time.perf_counter()
        assert client.change(FILE, text, 2 * k + 3)["diagnostics"] == []
        clean_s.append(time.perf_counter() - start)
    for what, times in (("typo -> E011", typo_s), ("fix -> no diagnostics", clean_s)):
        print(f"{what:22}  median {statistics.median(times) * 1e3:6.1f} ms  max {max(times) * 1e3:6.1f} ms  "
              f"({len(times)} changes, {len(text.splitlines())} lines)")
    first = 2 * args.changes + 2
    last = first + args.burst - 1
    uri = FILE.absolute().as_uri()
    start = time.perf_counter()
    for version in range(first, last + 1):
        client.send("textDocument/didChange", {"textDocument": {"uri": uri, "version": version},
                                               "contentChanges": [{"text": text}]})
    published = []
    while not published or published[-1] != last:
        published.append(client.wait_for(lambda m: m.get("method") == "textDocument/publishDiagnostics")
                         ["params"]["version"])
    print(f"burst of {args.burst} edits: the last one's diagnostics after {(time.perf_counter() - start) * 1e3:.1f} ms,"
          f" {len(published)} checks published")
    client.close()


if __name__ == "__main__":
    main()
