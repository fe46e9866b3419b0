"""``leafusd preview``: play an export in the browser, served from localhost.

The server (the standard library's ``ThreadingHTTPServer``) serves the viewer page at ``/`` (and
``/viewer.html``), the viewer's own assets at ``/viewer/<asset>`` (:mod:`leafusd.viewer`), and the export's files,
and nothing else:

- a folder: the files inside it;
- a .glb: that file alone; a .gltf: the file, and the buffers and images it names by relative URI.

A request path is split at ``/`` and each part is percent-decoded once. A part that decodes to ``.`` or ``..``,
holds a slash, a backslash or a NUL (``%2e%2e``, ``%2f``, ``%5c``), or is empty (``//etc``) is refused with 403.
What is left is resolved (symlinks included) and must lie inside the export's folder, or it is refused too, so a
symlink that points out of the folder serves nothing. Anything else not found is 404. It binds to 127.0.0.1
unless told otherwise.
"""

from __future__ import annotations

import errno
import json
import threading
import webbrowser
from collections.abc import Callable
from dataclasses import dataclass
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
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
        models = sorted(f for f in p.iterdir() if f.suffix.lower() in viewer.MODEL_SUFFIXES and f.is_file())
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
    if tgt.allowed is not None and rel not in tgt.allowed:
        raise Refused(HTTPStatus.NOT_FOUND)
    try:
        real = (tgt.folder / rel).resolve(strict=True)
    except (OSError, RuntimeError):  # missing, or a symlink loop
        raise Refused(HTTPStatus.NOT_FOUND) from None
    if not real.is_relative_to(tgt.folder):  # a symlink out of the export
        raise Refused(HTTPStatus.FORBIDDEN)
    if not real.is_file():
        raise Refused(HTTPStatus.NOT_FOUND)
    return real, None


class Handler(BaseHTTPRequestHandler):
    """GET and HEAD of the page, the viewer's assets and the export's files; nothing else."""

    server_version = "leafusd-preview"
    target: Target  # set on the subclass that serve() makes

    def do_GET(self) -> None:  # noqa: N802 (http.server's name)
        self._respond(body=True)

    def do_HEAD(self) -> None:  # noqa: N802
        self._respond(body=False)

    def _respond(self, *, body: bool) -> None:
        try:
            parts = request_parts(urlsplit(self.path).path if self.path.startswith("/") else self.path)
            path, data = resolve(self.target, parts)
            if data is None:
                data = path.read_bytes()
            kind = CONTENT_TYPES.get((path or Path(viewer.PAGE)).suffix.lower(), "application/octet-stream")
        except Refused as e:
            self.send_error(e.status)
            return
        except (UnicodeDecodeError, OSError):
            self.send_error(HTTPStatus.NOT_FOUND)
            return
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(data)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        if body:
            self.wfile.write(data)

    def log_message(self, format: str, *args) -> None:  # noqa: A002 (http.server's signature)
        pass  # quiet: the command prints its URL, not every request


def make_server(tgt: Target, *, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT) -> ThreadingHTTPServer:
    """A server for ``tgt`` bound to ``host:port`` (0: a free port), not yet serving."""
    if not 0 <= port <= 65535:
        raise InputError(f"port {port}: must be 0 (any free port) to 65535", parameter="port")
    handler = type("PreviewHandler", (Handler,), {"target": tgt})
    try:
        server = ThreadingHTTPServer((host, port), handler)
    except OSError as e:
        if e.errno == errno.EADDRINUSE:
            raise InputError(f"port {port}: {host}:{port} is already in use; choose another port, or 0 for a "
                             "free one", parameter="port") from None
        if e.errno in (errno.EACCES, errno.EPERM):
            raise InputError(f"port {port}: not allowed to listen on {host}:{port} ({e.strerror})",
                             parameter="port") from None
        raise InputError(f"host {host}: cannot listen there ({e.strerror or e})", parameter="host") from None
    server.daemon_threads = True
    return server


def url(server: ThreadingHTTPServer) -> str:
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
    announce(address)
    if open_browser:
        webbrowser.open(address)
    if started is not None:
        started.set()
    try:
        server.serve_forever(poll_interval=0.2)
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
    return {"url": address, "folder": str(tgt.folder), "model": tgt.model}
