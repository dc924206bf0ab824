"""`amp-run lsp`: the language server over stdio, on pygls.

A change is checked at once and its diagnostics published (a 100-primitive file checks in tens of
milliseconds), unless it waited while a check ran: then it is checked `SkillServer.BACKLOG_WAIT_S`
after that check, together with every change that waited with it. So a burst of edits costs a check
or two, not one each behind which the last waits, and edits the checker keeps up with are checked at
once; a request, and `shutdown`, first run the checks still due. Then every open file that uses it
is checked again (used files are read from the editor's buffers where they are open); hover,
completion, definition and the outline use the last text of the file that parsed, so they keep
working while a line is half written. Formatting is `amp-run fmt`'s, offered only for a file that
parses.
"""

from __future__ import annotations

import asyncio
import re
import sys
import time
from pathlib import Path
from typing import Optional

from lsprotocol import types as t
from pygls.exceptions import (FeatureNotificationError, JsonRpcException, JsonRpcInternalError, JsonRpcInvalidParams,
                              JsonRpcInvalidRequest, JsonRpcMethodNotFound, JsonRpcParseError,
                              JsonRpcServerNotInitialized)
from pygls.lsp.server import LanguageServer
from pygls.protocol import LanguageServerProtocol
from pygls.uris import to_fs_path

from amp_dsl import __version__
from amp_dsl.lang import files
from amp_dsl.lang import nodes as n
from amp_dsl.lsp import analysis as a

_COMPLETION_KINDS = {
    "keyword": t.CompletionItemKind.Keyword, "param": t.CompletionItemKind.Constant,
    "signal": t.CompletionItemKind.Variable, "frame": t.CompletionItemKind.Struct,
    "trajectory": t.CompletionItemKind.Value, "primitive": t.CompletionItemKind.Function,
    "call": t.CompletionItemKind.Function, "use": t.CompletionItemKind.Module, "axis": t.CompletionItemKind.Field,
    "unit": t.CompletionItemKind.Unit, "object": t.CompletionItemKind.Class, "site": t.CompletionItemKind.Field,
    "function": t.CompletionItemKind.Function, "segment": t.CompletionItemKind.Field,
    "world": t.CompletionItemKind.Module,
}
_SYMBOL_KINDS = {
    "param": t.SymbolKind.Constant, "signal": t.SymbolKind.Variable, "frame": t.SymbolKind.Struct,
    "trajectory": t.SymbolKind.Array, "use": t.SymbolKind.Module, "primitive": t.SymbolKind.Function,
    "adaptive primitive": t.SymbolKind.Method, "call": t.SymbolKind.Function,
}


def _lines(document) -> list[str]:
    """The document's lines as the protocol and the checker count them: ended by LF, CR LF or CR only
    (pygls's own split also ends a line at a form feed, U+2028 and others, which editors do not). Kept
    with the text they were split from: a check converts every finding's range."""
    source = document.source
    kept = getattr(document, "amp_lines", None)
    if kept is None or kept[0] is not source:
        kept = document.amp_lines = (source, _lf(source).split("\n"))
    return kept[1]


def _range(span: n.Span, document) -> t.Range:
    """A checker span (from 1, in characters, end exclusive) as a protocol range (from 0, in the client's
    code units: UTF-16 unless it asked for another)."""
    codec, lines = document.position_codec, _lines(document)
    start = t.Position(span.line - 1, max(span.column - 1, 0))
    end = t.Position(span.end_line - 1, max(span.end_column - 1, 0))
    return t.Range(codec.position_to_client_units(lines, start), codec.position_to_client_units(lines, end))


def _lf(text: str) -> str:
    """The text with the protocol's three line endings (CR LF, CR, LF) as LF: the checker counts lines by
    LF, and positions (line, character in the line) are the same either way."""
    return text.replace("\r\n", "\n").replace("\r", "\n")


def _resolved(uri: str, path: Optional[str] = None) -> Optional[Path]:
    """The file a `file:` URI names (or its document's `path`, which pygls read from the URI as the editor
    sent it: a `#` in a name is a fragment to the URI's unquoted form), resolved as the checker resolves a
    used file; None for other URIs."""
    path = path or (to_fs_path(uri) if uri.startswith("file:") else None)
    try:
        return files.resolved(Path(path)) if path else None
    except files.FileProblem:
        return None


def _is_open(workspace, uri: str) -> bool:
    from urllib.parse import unquote

    return unquote(uri) in workspace.text_documents


def _document(ls: "SkillServer", params):
    """The open document a request names; a file the editor has not opened is refused (pygls would read
    it from disk, and fail with a traceback for one that is not there)."""
    uri = params.text_document.uri
    if not _is_open(ls.workspace, uri):
        raise JsonRpcInvalidParams(f"{uri} is not open; open it (textDocument/didOpen) first")
    return ls.workspace.get_text_document(uri)


def _at(ls: "SkillServer", params) -> tuple[int, int]:
    """A request's position as the checker counts: line and character from 1."""
    document = _document(ls, params)
    position = document.position_codec.position_from_client_units(_lines(document), params.position)
    return position.line + 1, position.character + 1


def _diagnostic(d, document) -> t.Diagnostic:
    severity = t.DiagnosticSeverity.Error if d.is_error else t.DiagnosticSeverity.Warning
    return t.Diagnostic(range=_range(d.span, document), message=d.message, severity=severity, code=d.code,
                        source="amp-run")


NOT_JSON_RPC = 'not a JSON-RPC 2.0 message (it needs `"jsonrpc": "2.0"`, and `method` or `id`)'
_ANSWERED = object()  # a request refused while it was read: its error is sent, nothing more to handle


def _valid_id(value) -> bool:
    """A JSON-RPC id: a string, a whole number (not a truth value) or null."""
    return value is None or isinstance(value, str) or (isinstance(value, int) and not isinstance(value, bool))


class _Protocol(LanguageServerProtocol):
    """pygls's protocol, answering a request whose params do not fit its method (`hover` with no position,
    a line of -1): pygls logs such a request and never answers it, and the editor waits for ever. Before
    `initialize`, requests get the protocol's -32002 and notifications but `exit` are dropped, as the
    protocol asks (pygls answered hover with null and a didOpen with an error message); a second
    `initialize` is refused with -32600 (pygls answered it again)."""

    def _handle_request(self, msg_id, method_name: str, params):
        if self._workspace is None and method_name != t.INITIALIZE:
            self._send_response(msg_id, error=JsonRpcServerNotInitialized().to_response_error())
            return
        if self._workspace is not None and method_name == t.INITIALIZE:  # the protocol allows it once
            self._send_response(msg_id, error=JsonRpcInvalidRequest("the server is already initialized")
                                .to_response_error())
            return
        if method_name == t.SHUTDOWN:  # what was typed last is published before the answer
            self._server.up_to_date()
        super()._handle_request(msg_id, method_name, params)

    def _handle_notification(self, method_name: str, params):
        if method_name == t.EXIT:  # a check due after the output is closed would fail on every write
            self._server.cancel_due()
        if self._workspace is None and method_name != t.EXIT:
            return
        if method_name in (t.TEXT_DOCUMENT_DID_CHANGE, t.TEXT_DOCUMENT_DID_CLOSE) and not (
                hasattr(params, "text_document") and _is_open(self._workspace, params.text_document.uri)):
            return  # a document never opened: nothing to change (pygls popped up a KeyError)
        super()._handle_notification(method_name, params)

    def send_unattributed(self, error: JsonRpcException) -> None:
        """An error answering a message whose id is unknown: a plain dict, since pygls's own response leaves
        out an id of None, which JSON-RPC requires as null."""
        self._send_data({"jsonrpc": "2.0", "id": None, "error": {"code": error.CODE, "message": error.message}})

    def structure_message(self, data):
        if isinstance(data, dict) and "id" in data and not _valid_id(data["id"]):
            self.send_unattributed(JsonRpcInvalidRequest("a message's id is a number or a string"))
            return _ANSWERED
        if isinstance(data, dict) and "id" in data and data.get("jsonrpc") != "2.0":  # pygls dropped "1.0"
            self.send_unattributed(JsonRpcInvalidRequest(NOT_JSON_RPC))
            return _ANSWERED
        if isinstance(data, dict) and "id" in data and str(data.get("method", "")).startswith("$/"):
            # the protocol's `$/` methods are notifications; as a request, the protocol asks for this error
            self._send_response(data["id"], error=JsonRpcMethodNotFound(f"{data['method']} is not a request")
                                .to_response_error())
            return _ANSWERED
        try:
            return super().structure_message(data)
        except JsonRpcException as error:
            if "id" in data and "method" in data:
                self._send_response(data["id"], error=error.to_response_error())
                return _ANSWERED
            raise

    def handle_message(self, message):
        if message is _ANSWERED:
            return
        request = getattr(message, "id", None) is not None and getattr(message, "method", t.EXIT) != t.EXIT
        if self._shutdown and request:  # pygls drops it without a word, and the editor would wait for ever
            error = JsonRpcInvalidRequest("the server is shutting down: after shutdown only exit is accepted")
            self._send_response(message.id, error=error.to_response_error())
            return
        super().handle_message(message)


class _Resynchronising:
    """The server's stdin as pygls reads it, able to find the next message after a malformed header.
    pygls reads headers line by line and skips what it cannot parse; after a header without a valid
    Content-Length it would take every later body together with the next header as one line and answer
    nothing again. A line is cut before a `Content-Length:` that does not start it. Header names are
    read in any case, as HTTP's; a length beyond `MAX_BODY` is a header skipped (pygls's read of it
    ended the server)."""

    MARK = b"content-length:"
    MAX_BODY = 1 << 30
    LENGTH = re.compile(rb"content-length:\s*(\d+)\s*$", re.IGNORECASE)

    def __init__(self, raw):
        self.raw, self.pending = raw, b""

    def readline(self) -> bytes:
        line, self.pending = self.pending or self.raw.readline(), b""
        cut = line.lower().find(self.MARK, 1)
        if cut > 0:
            line, self.pending = line[:cut], line[cut:]
        length = self.LENGTH.match(line)
        if length is not None:
            size = int(length[1])
            return b"Content-Length: %d\r\n" % size if size <= self.MAX_BODY else b"X-Refused: too long\r\n"
        return line

    def read(self, size: int) -> bytes:
        head, self.pending = self.pending[:size], self.pending[size:]
        return head + (self.raw.read(size - len(head)) if size > len(head) else b"")


class SkillServer(LanguageServer):
    """The server plus, per open file, its latest analysis and the latest one of a text that parsed."""

    #: an edit handled this soon after a check ended waited while it ran (s): reading a message takes well
    #: under a millisecond. It is checked BACKLOG_WAIT_S after that check, with the edits that waited with it
    #: (50 quick edits of a 700-line file were 50 checks of 47 ms each, the last published 2.3 s late)
    QUEUED_S = 0.01
    BACKLOG_WAIT_S = 0.02

    def __init__(self):
        super().__init__("amp-run", __version__, text_document_sync_kind=t.TextDocumentSyncKind.Full,
                         protocol_cls=_Protocol)
        self.latest: dict[str, a.Analysis] = {}
        self.parsed: dict[str, a.Analysis] = {}
        self._due: dict[str, asyncio.TimerHandle] = {}
        self._check_ended = -float("inf")

    def changed(self, uri: str) -> None:
        """An edit: checked at once, or, if it waited while a check ran, with the edits that waited with it."""
        if uri in self._due:
            return  # the due check reads the text as it is then
        if time.monotonic() - self._check_ended < self.QUEUED_S:
            self._due[uri] = asyncio.get_running_loop().call_later(self.BACKLOG_WAIT_S, self._check_due, uri)
        else:
            self.check(uri)

    def _check_due(self, uri: str) -> None:
        """A due check, of a file still open (closed under another spelling of its URI, it is not). It runs
        outside any handler, so an error in it is reported as pygls reports one in a handler, to the editor,
        instead of escaping into the request that ran it or into the event loop."""
        self._cancel_due(uri)
        if not _is_open(self.workspace, uri):
            return
        try:
            self.check(uri)
        except Exception:  # as pygls reports a handler's
            self._report_server_error(JsonRpcInternalError.of(sys.exc_info()), FeatureNotificationError)

    def _cancel_due(self, uri: str) -> None:
        due = self._due.pop(uri, None)
        if due is not None:
            due.cancel()

    def cancel_due(self) -> None:
        for uri in list(self._due):
            self._cancel_due(uri)

    def check(self, uri: str) -> None:
        """Check the file and publish its findings, then those of every open file that uses it."""
        self._cancel_due(uri)
        self._check(uri)
        self._check_users(uri)
        self._check_ended = time.monotonic()

    def up_to_date(self) -> None:
        """Before answering a request or `shutdown`: the due checks, now (one may be of a file it uses)."""
        for uri in list(self._due):
            self._check_due(uri)

    def _check_users(self, uri: str) -> None:
        path = _resolved(uri)
        for other, analysis in list(self.latest.items()):
            if other != uri and path is not None and path in analysis.uses:
                self._check(other)

    def _check(self, uri: str) -> None:
        document = self.workspace.get_text_document(uri)
        analysis = a.analyse(_lf(document.source), to_fs_path(uri) or uri, self._buffers(uri))
        self.latest[uri] = analysis
        if analysis.parsed:
            self.parsed[uri] = analysis
        self.text_document_publish_diagnostics(t.PublishDiagnosticsParams(
            uri=uri, version=document.version, diagnostics=[_diagnostic(d, document) for d in analysis.diagnostics]))

    def _buffers(self, uri: str) -> dict[Path, str]:
        """The other open files' texts as the editor has them, by resolved path (a used one is read so)."""
        out = {}
        for other, document in self.workspace.text_documents.items():
            path = _resolved(other, getattr(document, "path", None))
            if other != uri and path is not None:
                out[path] = _lf(document.source)
        return out

    def forget(self, uri: str) -> None:
        """A closed file: its findings cleared, and the files that use it checked with it as saved."""
        self._cancel_due(uri)
        self.latest.pop(uri, None)
        self.parsed.pop(uri, None)
        self.text_document_publish_diagnostics(t.PublishDiagnosticsParams(uri=uri, diagnostics=[]))
        self._check_users(uri)

    def report_server_error(self, error: Exception, source) -> None:
        """A message that could not be read is answered as JSON-RPC asks (id null): -32700 for a body that
        is not JSON, -32600 for JSON that is no message. pygls showed either as an error popup."""
        if source is JsonRpcException:  # raised while a message was read, before any handler ran
            unreadable = isinstance(error, ValueError)  # json's errors and a bad UTF-8 byte are ValueErrors
            self.protocol.send_unattributed(JsonRpcParseError(str(error)) if unreadable else JsonRpcInvalidRequest(
                NOT_JSON_RPC))
            return
        super().report_server_error(error, source)

    def known(self, uri: str) -> Optional[a.Analysis]:
        """The analysis of the file's current text if it parsed, else of its last text that did."""
        return self.parsed.get(uri) or self.latest.get(uri)


server = SkillServer()


@server.feature(t.TEXT_DOCUMENT_DID_OPEN)
def _opened(ls: SkillServer, params: t.DidOpenTextDocumentParams) -> None:
    ls.check(params.text_document.uri)


@server.feature(t.TEXT_DOCUMENT_DID_CHANGE)
def _changed(ls: SkillServer, params: t.DidChangeTextDocumentParams) -> None:
    ls.changed(params.text_document.uri)


@server.feature(t.TEXT_DOCUMENT_DID_CLOSE)
def _closed(ls: SkillServer, params: t.DidCloseTextDocumentParams) -> None:
    ls.forget(params.text_document.uri)


def _current(ls: SkillServer, uri: str) -> Optional[a.Analysis]:
    """The analysis for a position request: the current text for the words, the last parsed one for
    what they mean."""
    ls.up_to_date()
    known = ls.known(uri)
    latest = ls.latest.get(uri)
    if known is None or latest is None or known is latest:
        return known
    written = a.written_declarations(latest.text)  # the lines of the text as it is now
    stale = sorted((d.kind, d.name, d.detail) for d in written) != sorted((d.kind, d.name, d.detail)
                                                                          for d in known.ordered)
    return a.Analysis(latest.text, latest.path, latest.diagnostics, known.source, known.checker, written, stale)


@server.feature(t.TEXT_DOCUMENT_HOVER)
def _hover(ls: SkillServer, params: t.HoverParams) -> Optional[t.Hover]:
    analysis = _current(ls, params.text_document.uri)
    found = analysis and a.hover(analysis, *_at(ls, params))
    if not found:
        return None
    text, span = found
    document = _document(ls, params)
    return t.Hover(contents=t.MarkupContent(kind=t.MarkupKind.Markdown, value=text), range=_range(span, document))


@server.feature(t.TEXT_DOCUMENT_COMPLETION, t.CompletionOptions(trigger_characters=["."]))
def _complete(ls: SkillServer, params: t.CompletionParams) -> t.CompletionList:
    analysis = _current(ls, params.text_document.uri)
    items = [] if analysis is None else a.completions(analysis, *_at(ls, params))
    return t.CompletionList(is_incomplete=False, items=[
        t.CompletionItem(label=c.label, kind=_COMPLETION_KINDS.get(c.kind), detail=c.detail or None) for c in items])


@server.feature(t.TEXT_DOCUMENT_DEFINITION)
def _definition(ls: SkillServer, params: t.DefinitionParams) -> Optional[t.Location]:
    analysis = _current(ls, params.text_document.uri)
    found = analysis and a.definition(analysis, *_at(ls, params))
    if not found:
        return None
    path, span = found
    if path != analysis.path:  # a used, world or demonstration file: its start
        uri = Path(path).resolve().as_uri()  # the file the checker reads: `lib/../x.mpnet` and links resolved
        return t.Location(uri=uri, range=t.Range(t.Position(0, 0), t.Position(0, 0)))
    document = _document(ls, params)
    return t.Location(uri=params.text_document.uri, range=_range(span, document))


@server.feature(t.TEXT_DOCUMENT_DOCUMENT_SYMBOL)
def _outline(ls: SkillServer, params: t.DocumentSymbolParams) -> list[t.DocumentSymbol]:
    analysis = _current(ls, params.text_document.uri)
    found = analysis and a.outline(analysis)
    if not found:
        return []
    name, span, name_span, declarations = found
    document = _document(ls, params)
    children = [t.DocumentSymbol(name=d.name, kind=_SYMBOL_KINDS[d.kind], range=_range(d.whole, document),
                                 selection_range=_range(d.span, document), detail=d.kind) for d in declarations]
    return [t.DocumentSymbol(name=name, kind=t.SymbolKind.Module, range=_range(span, document),
                             selection_range=_range(name_span, document), detail="skill", children=children)]


@server.feature(t.TEXT_DOCUMENT_FORMATTING)
def _format(ls: SkillServer, params: t.DocumentFormattingParams) -> list[t.TextEdit]:
    from amp_dsl.lang.formatter import reformat

    document = _document(ls, params)
    text = document.source
    formatted, _ = reformat(text)
    if formatted is None or formatted == text:
        return []
    lines = _lines(document)
    end = document.position_codec.position_to_client_units(lines, t.Position(len(lines) - 1, len(lines[-1])))
    return [t.TextEdit(range=t.Range(t.Position(0, 0), end), new_text=formatted)]


def main() -> None:
    """Serve until `exit`; the process ends with 0 after `shutdown`, else 1, as the protocol asks (pygls's
    own exit code is lost in its event loop)."""
    server.start_io(stdin=_Resynchronising(sys.stdin.buffer))
    sys.exit(0 if server.protocol._shutdown else 1)
