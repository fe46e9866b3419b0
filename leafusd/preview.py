"""``leafusd preview``: play an export in the browser, served from localhost.

The server serves the viewer page at ``/`` (and
``/viewer.html``), the viewer's own assets at ``/viewer/<asset>`` (:mod:`leafusd.viewer`), and the export's files,
and nothing else:

- a folder: the files inside it;
- a .glb: that file alone; a .gltf: the file, and the buffers and images it names by relative URI.

A request path is split at ``/`` and each part is percent-decoded once. A part that decodes to ``.`` or ``..``,
holds a slash, a backslash or a NUL (``%2e%2e``, ``%2f``, ``%5c``), or is empty (``//etc``) is refused with 403.
What is left is resolved (symlinks included) and must lie inside the export's folder, or it is refused too, so a
symlink that points out of the folder serves nothing. A hidden name (a part that starts with ``.``: a dotfile,
export's staging folder, a writer's temporary, the export's lock) is not one of the export's published files and
is 404, as is anything else not found. It binds to 127.0.0.1 unless told otherwise.

The server holds up to what a browser on the same machine needs, and no more (:class:`PreviewServer`): a
connection gets a thread only once its request's head has come whole, within :data:`IDLE_SECONDS` of its
opening, else it is closed; at most :data:`THREADS` threads answer, and past :data:`MAX_CONNECTIONS` open
connections a new one gets 503 at once. A request without an HTTP version (HTTP/0.9) gets 505. HEAD reads a
file's size only, and a GET streams the file (``socket.sendfile``), never holding it whole.
"""

from __future__ import annotations

import errno
import io
import json
import logging
import os
import queue
import selectors
import socket
import threading
import time
import webbrowser
from collections.abc import Callable
from dataclasses import dataclass
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, HTTPServer
from pathlib import Path
from urllib.parse import unquote, urlsplit

from . import viewer
from .errors import InputError
from .files.kind import check_input

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8000
CONTENT_TYPES = {
    ".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8", ".css": "text/css; charset=utf-8",
    ".glb": "model/gltf-binary", ".gltf": "model/gltf+json", ".bin": "application/octet-stream",
    ".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg", ".json": "application/json",
    ".usda": "text/plain; charset=utf-8", ".md": "text/plain; charset=utf-8",
}
#: A connection whose request has not come whole this long after it opened is closed; a reply that cannot be
#: sent on for this long (a reader that stopped reading) is dropped.
IDLE_SECONDS = 10.0
#: Threads that answer requests: a page loads its model and a dozen assets, a few tabs at once.
THREADS = 32
#: Open connections (waiting for their request, or answered); a new one past them gets 503 at once. Far below
#: the usual limit of 1024 open files.
MAX_CONNECTIONS = 512
#: The most a request's line and headers may take (http.server's limit for one line); longer gets 431.
MAX_HEAD = 65536
#: What a connection refused for want of room gets, sent without waiting.
BUSY_REPLY = b"HTTP/1.0 503 Service Unavailable\r\nContent-Length: 0\r\nConnection: close\r\n\r\n"
HEAD_TOO_LARGE = (b"HTTP/1.0 431 Request Header Fields Too Large\r\nContent-Length: 0\r\nConnection: close"
                  b"\r\n\r\n")

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Target:
    """What a preview serves: ``folder`` (resolved), the model the page plays (relative to it, with ``/``), and
    the only files it may serve (relative paths), or None for every file inside the folder."""

    folder: Path
    model: str
    allowed: frozenset[str] | None


def target(path: str | Path) -> Target:
    """The export a preview of ``path`` (an export folder, or a .glb or .gltf) serves."""
    p = check_input(path, want="file or folder")
    if p.is_dir():
        models = sorted(f for f in p.iterdir()  # not a hidden one: a writer's temporary is none of the export's
                        if f.suffix.lower() in viewer.MODEL_SUFFIXES and not hidden([f.name]) and f.is_file())
        if not models:
            raise InputError(f"{p}: holds no .glb or .gltf to preview", parameter="path")
        best = next((m for m in models if m.suffix.lower() == ".glb"), models[0])  # the self-contained one
        return Target(p.resolve(), best.name, None)
    if not p.exists():
        raise InputError(f"{p}: no such file or folder", parameter="path")
    if p.suffix.lower() not in viewer.MODEL_SUFFIXES:
        raise InputError(f"{p}: not an export folder, a .glb or a .gltf", parameter="path")
    allowed = {p.name}
    if p.suffix.lower() == ".gltf":
        try:
            doc = json.loads(p.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            raise InputError(f"{p}: not a glTF JSON file ({e})") from None
        if not isinstance(doc, dict):
            raise InputError(f"{p}: not a glTF JSON file (its JSON is {type(doc).__name__}, not an object)")
        for key in ("buffers", "images"):
            if not isinstance(doc.get(key, []), list):
                raise InputError(f"{p}: not a glTF JSON file ({key} is {type(doc[key]).__name__}, not an array)")
        for item in doc.get("buffers", []) + doc.get("images", []):
            uri = item.get("uri") if isinstance(item, dict) else None
            if isinstance(uri, str) and not uri.startswith("data:") and "://" not in uri:
                allowed.add(unquote(uri))
    return Target(p.parent.resolve(), p.name, frozenset(allowed))


class Refused(Exception):
    """A request path that the server will not map to a file: its HTTP status."""

    def __init__(self, status: HTTPStatus):
        super().__init__(status.phrase)
        self.status = status


def request_parts(raw_path: str) -> list[str]:
    """The decoded parts of a request path (``/a/b%20c`` -> ``["a", "b c"]``; ``/`` -> ``[]``), refusing
    traversal, encoded separators and empty parts (403)."""
    if not raw_path.startswith("/"):
        raise Refused(HTTPStatus.BAD_REQUEST)
    parts = raw_path[1:].split("/")
    if parts == [""]:
        return []
    decoded = []
    for part in parts:
        d = unquote(part, errors="strict")
        if d in ("", ".", "..") or any(c in d for c in "/\\\x00") or ":" in d:
            raise Refused(HTTPStatus.FORBIDDEN)
        decoded.append(d)
    return decoded


def hidden(parts: tuple[str, ...] | list[str]) -> bool:
    """Whether a path inside the export (its parts) is hidden: a dotfile, or inside a hidden folder. The export
    publishes no such name; its staging folder, a writer's temporaries and its lock are all of them."""
    return any(part.startswith(".") for part in parts)


def resolve(tgt: Target, parts: list[str]) -> tuple[Path | None, bytes | None]:
    """The file a request for ``parts`` serves, or the page's bytes; raises Refused."""
    if not parts or parts == [viewer.PAGE]:
        return None, viewer.page(tgt.model).encode("utf-8")
    if parts[0] == viewer.ASSET_DIR and len(parts) > 1:
        name = "/".join(parts[1:])
        if name in viewer.ASSETS:
            return viewer.asset(name), None
        raise Refused(HTTPStatus.NOT_FOUND)
    rel = "/".join(parts)
    if hidden(parts) or (tgt.allowed is not None and rel not in tgt.allowed):
        raise Refused(HTTPStatus.NOT_FOUND)
    try:
        real = (tgt.folder / rel).resolve(strict=True)
    except (OSError, RuntimeError):  # missing, or a symlink loop
        raise Refused(HTTPStatus.NOT_FOUND) from None
    if not real.is_relative_to(tgt.folder):  # a symlink out of the export
        raise Refused(HTTPStatus.FORBIDDEN)
    if hidden(real.relative_to(tgt.folder).parts) or not real.is_file():  # a symlink to a hidden file, a folder
        raise Refused(HTTPStatus.NOT_FOUND)
    return real, None


class Handler(BaseHTTPRequestHandler):
    """GET and HEAD of the page, the viewer's assets and the export's files; nothing else. It answers the
    requests whose heads :class:`PreviewServer` has read: ``request`` is the socket and those bytes."""

    server_version = "leafusd-preview"
    target: Target  # set on the subclass that make_server() makes
    server: PreviewServer

    def setup(self) -> None:
        self.request, head = self.request
        self.timeout = self.server.idle_seconds  # each send of the reply, past the head
        super().setup()
        self.rfile.close()
        self.rfile = io.BytesIO(head)

    def parse_request(self) -> bool:
        self.requestline = str(self.raw_requestline, "iso-8859-1").rstrip("\r\n")
        if len(self.requestline.split()) == 2:  # "GET /": no version, HTTP/0.9
            self.command, self.close_connection = None, True
            self.request_version = "HTTP/1.0"  # a reply with a status line
            self.send_error(HTTPStatus.HTTP_VERSION_NOT_SUPPORTED, "HTTP/0.9 is not served: send HTTP/1.0 or 1.1")
            return False
        return super().parse_request()

    def do_GET(self) -> None:  # noqa: N802 (http.server's name)
        self._respond(body=True)

    def do_HEAD(self) -> None:  # noqa: N802
        self._respond(body=False)

    def _respond(self, *, body: bool) -> None:
        try:
            parts = request_parts(urlsplit(self.path).path if self.path.startswith("/") else self.path)
            path, data = resolve(self.target, parts)
            kind = CONTENT_TYPES.get((path or Path(viewer.PAGE)).suffix.lower(), "application/octet-stream")
            if data is not None:
                self._send(kind, len(data))
                if body:
                    self.wfile.write(data)
            elif not body:  # HEAD: the size, not the bytes
                self._send(kind, path.stat().st_size)
            else:
                with path.open("rb") as f:
                    size = os.fstat(f.fileno()).st_size
                    self._send(kind, size)
                    self.wfile.flush()
                    self.connection.sendfile(f, 0, size)  # streamed by the kernel, or in 8 KiB blocks
        except Refused as e:
            self.send_error(e.status)
        except (UnicodeDecodeError, FileNotFoundError, PermissionError, IsADirectoryError):
            self.send_error(HTTPStatus.NOT_FOUND)

    def _send(self, kind: str, length: int) -> None:
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(length))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()

    def log_message(self, format: str, *args) -> None:  # noqa: A002 (http.server's signature)
        log.debug(format, *args)  # quiet: the command prints its URL, not every request (--debug shows them)


def head_complete(head: bytes) -> bool:
    """Whether the bytes of a request hold its whole head: the line and headers up to the blank line, or a first
    line without a version (HTTP/0.9 has no headers)."""
    line, newline, _ = head.partition(b"\n")
    return b"\r\n\r\n" in head or b"\n\n" in head or bool(newline and len(line.split()) != 3)


class PreviewServer(HTTPServer):
    """An HTTP server whose threads only answer requests that have come whole.

    The accepting thread (``serve_forever``) hands each connection to a waiting room, one thread with a
    selector, that reads the request's head without blocking: a connection that sends nothing (or not its whole
    head) for ``idle_seconds`` after it opened is closed, and holds no thread meanwhile. Whole requests queue
    for ``threads`` answering threads. Past ``max_connections`` open connections, a new one gets 503 at once.
    """

    request_queue_size = 128  # connections the kernel holds until accepted (socketserver's 5 drops a burst)

    def __init__(self, address: tuple[str, int], handler: type[Handler], *, threads: int = THREADS,
                 idle_seconds: float = IDLE_SECONDS, max_connections: int = MAX_CONNECTIONS):
        self.idle_seconds, self.max_connections = idle_seconds, max_connections
        self.open_connections = 0
        self._count = threading.Lock()
        self._arrivals: queue.SimpleQueue = queue.SimpleQueue()  # from accept to the waiting room; None: stop
        self._ready: queue.SimpleQueue = queue.SimpleQueue()  # whole requests for the threads; None: stop
        self._wake, self._waker = socket.socketpair()
        self._threads: list[threading.Thread] = []
        try:
            super().__init__(address, handler)
        except OSError:
            self._wake.close()
            self._waker.close()
            raise
        self._threads = [threading.Thread(target=self._wait_for_heads, name="leafusd-preview-door", daemon=True)]
        self._threads += [threading.Thread(target=self._answer, name=f"leafusd-preview-{k}", daemon=True)
                          for k in range(threads)]
        for t in self._threads:
            t.start()

    def process_request(self, request: socket.socket, client_address) -> None:
        with self._count:
            full = self.open_connections >= self.max_connections
            self.open_connections += not full
        if full:
            _refuse(request, BUSY_REPLY)
            return
        request.setblocking(False)
        head = bytearray()
        if self._read(request, client_address, head):  # most requests are there whole when accepted: no hop
            return
        self._arrivals.put((request, client_address, head))
        self._waker.send(b"\0")

    def _closed(self, request: socket.socket) -> None:
        with self._count:  # first: a client that sees the close sees the count without it
            self.open_connections -= 1
        self.shutdown_request(request)

    def _wait_for_heads(self) -> None:
        waiting: dict[socket.socket, tuple[float, object, bytearray]] = {}  # deadline, address, head so far
        with selectors.DefaultSelector() as sel:
            sel.register(self._wake, selectors.EVENT_READ)
            while True:
                soonest = min((d for d, _, _ in waiting.values()), default=None)
                events = sel.select(None if soonest is None else max(0.0, soonest - time.monotonic()))
                for key, _ in events:
                    if key.fileobj is self._wake:
                        if not self._admit(sel, waiting):
                            for request in waiting:
                                self._closed(request)
                            self._wake.close()
                            return
                    else:
                        self._read_head(sel, waiting, key.fileobj)
                now = time.monotonic()
                for request in [r for r, (d, _, _) in waiting.items() if d <= now]:  # idle too long
                    sel.unregister(request)
                    del waiting[request]
                    self._closed(request)

    def _admit(self, sel: selectors.BaseSelector, waiting: dict) -> bool:
        """Take the new connections into the waiting room; False once the server closes."""
        self._wake.recv(4096)
        while True:
            try:
                item = self._arrivals.get_nowait()
            except queue.Empty:
                return True
            if item is None:
                return False
            request, address, head = item
            waiting[request] = (time.monotonic() + self.idle_seconds, address, head)
            sel.register(request, selectors.EVENT_READ)

    def _read_head(self, sel: selectors.BaseSelector, waiting: dict, request: socket.socket) -> None:
        _, address, head = waiting[request]
        if self._read(request, address, head):
            sel.unregister(request)
            del waiting[request]

    def _read(self, request: socket.socket, address, head: bytearray) -> bool:
        """Read what has come of a request's head into ``head``; True when that is the end of its waiting: whole
        (queued for a thread), too large (431), or closed."""
        try:
            chunk = request.recv(MAX_HEAD + 1 - len(head))
        except BlockingIOError:
            return False
        except OSError:
            chunk = b""
        head += chunk
        if chunk and not head_complete(head) and len(head) <= MAX_HEAD:
            return False  # more to come
        if not chunk:  # the client closed, or the connection failed
            self._closed(request)
        elif len(head) > MAX_HEAD and not head_complete(head):
            with self._count:
                self.open_connections -= 1
            _refuse(request, HEAD_TOO_LARGE)
        else:
            self._ready.put((request, address, bytes(head)))
        return True

    def _answer(self) -> None:
        while (job := self._ready.get()) is not None:
            request, address, head = job
            try:
                self.finish_request((request, head), address)
            except Exception:
                self.handle_error(request, address)
            finally:
                self._closed(request)

    def handle_error(self, request, client_address) -> None:
        # a reader gone or too slow (a reset, a broken pipe, a timed-out send) is no error of the server's
        log.debug("preview: %s: request failed", client_address, exc_info=True)

    def server_close(self) -> None:
        super().server_close()
        if not self._threads:  # the bind failed: nothing started
            return
        self._arrivals.put(None)
        self._waker.send(b"\0")
        self._waker.close()
        for _ in self._threads[1:]:
            self._ready.put(None)


def _refuse(request: socket.socket, reply: bytes) -> None:
    """Send a short reply without waiting for the client, and close."""
    try:
        request.setblocking(False)
        request.send(reply)
    except OSError:
        pass
    request.close()


def make_server(tgt: Target, *, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, threads: int = THREADS,
                idle_seconds: float = IDLE_SECONDS, max_connections: int = MAX_CONNECTIONS) -> PreviewServer:
    """A server for ``tgt`` bound to ``host:port`` (0: a free port), not yet serving; ``threads``,
    ``idle_seconds`` and ``max_connections`` are :class:`PreviewServer`'s."""
    if not 0 <= port <= 65535:
        raise InputError(f"port {port}: must be 0 (any free port) to 65535", parameter="port")
    handler = type("PreviewHandler", (Handler,), {"target": tgt})
    try:
        return PreviewServer((host, port), handler, threads=threads, idle_seconds=idle_seconds,
                             max_connections=max_connections)
    except OSError as e:
        if e.errno == errno.EADDRINUSE:
            raise InputError(f"port {port}: {host}:{port} is already in use; choose another port, or 0 for a "
                             "free one", parameter="port") from None
        if e.errno in (errno.EACCES, errno.EPERM):
            raise InputError(f"port {port}: not allowed to listen on {host}:{port} ({e.strerror})",
                             parameter="port") from None
        raise InputError(f"host {host}: cannot listen there ({e.strerror or e})", parameter="host") from None


def url(server: HTTPServer) -> str:
    host, port = server.server_address[:2]
    shown = f"[{host}]" if ":" in str(host) else host
    return f"http://{shown}:{port}/"


def serve(path: str | Path, *, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, open_browser: bool = True,
          announce: Callable[[str], None] = print, started: threading.Event | None = None) -> dict:
    """Serve a preview of ``path`` until interrupted (Ctrl-C); ``announce`` gets the URL first. Returns a summary
    of what was served."""
    tgt = target(path)
    server = make_server(tgt, host=host, port=port)
    address = url(server)
    try:  # a Ctrl-C from the announcement on stops the server as cleanly as one while it serves
        announce(address)
        if open_browser:
            webbrowser.open(address)
        if started is not None:
            started.set()
        server.serve_forever(poll_interval=0.2)
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
    return {"url": address, "folder": str(tgt.folder), "model": tgt.model}
