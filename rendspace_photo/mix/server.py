"""The mixer's HTTP server: the standard library's threading server, on loopback by default.

Why the standard library: the mixer serves one user on one machine — a page, three static
files and a handful of JSON and binary endpoints — so ``http.server.ThreadingHTTPServer`` is
enough, starts in milliseconds and adds no dependency. Live frames are plain HTTP requests on a
kept-alive connection with at most one in flight (the page sends the newest state when the last
frame arrives, so a drag never queues stale frames); measured round trips are in
``rendspace bench`` (the ``mix`` rows), and a WebSocket would save only the request headers.

Every request is validated before any work. Bad requests get a 4xx with ``{"error": …}`` and
one log line on stderr; the server keeps serving. Requests must name this server in ``Host``
(no DNS rebinding) and POST bodies must be ``application/json`` (a page on another origin cannot
send that without a CORS preflight, which is never granted), so other web pages cannot drive it.

Endpoints
---------
``GET /`` the page; ``GET /static/…`` its script and style; ``GET /api/space`` what the page
builds itself from; ``GET /api/thumbs`` RGBA8 thumbnails; ``GET /api/basis?level=K&region=x,y,w,h``
the WebGL path's basis of a level region (half-float light images, or a compressed space's
factors: ``MixSession.factors``); ``POST /api/frame`` a picture (RGBA8) or the
linear mix (``"format": "f32"``); ``POST /api/resolve`` the weight matrices of a look;
``POST /api/daylight`` sun or sky weights; ``POST /api/open`` a look file's text;
``POST /api/save`` and ``POST /api/export`` files in the allowed folder.
"""
from __future__ import annotations

import json
import socket
import sys
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from urllib.parse import parse_qs, urlsplit

from ..errors import InputError, OutputExistsError
from .session import PathOutsideError

__all__ = ["MixServer", "MAX_BODY"]

#: Largest request body accepted [bytes] (a look with 2,305 patch weights is ~100 kB).
MAX_BODY = 4 << 20
_STATIC = {"/": ("index.html", "text/html; charset=utf-8"),
           "/index.html": ("index.html", "text/html; charset=utf-8"),
           "/static/mixer.js": ("mixer.js", "text/javascript; charset=utf-8"),
           "/static/mixer.css": ("mixer.css", "text/css; charset=utf-8")}


class _Refused(Exception):
    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status


def _status_of(exc: Exception) -> int:
    if isinstance(exc, _Refused):
        return exc.status
    if isinstance(exc, PathOutsideError):
        return HTTPStatus.FORBIDDEN
    if isinstance(exc, OutputExistsError):
        return HTTPStatus.CONFLICT
    return HTTPStatus.BAD_REQUEST


def _no_constant(name):
    raise ValueError(f"{name} is not allowed in JSON")


class _Handler(BaseHTTPRequestHandler):
    server: MixServer   # the server that made this handler (typed for the checker)
    protocol_version = "HTTP/1.1"       # keep-alive: live frames reuse one connection
    server_version = "rendspace-mix"

    # --- plumbing ------------------------------------------------------------------------------
    def setup(self):
        super().setup()
        # Headers and body leave as two writes; with Nagle's algorithm the body then waits for
        # the browser's delayed ACK (40 ms a frame measured here). Send at once instead.
        self.connection.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

    def log_message(self, format, *args):  # access log off; refusals are logged by _fail
        pass

    def _send(self, status, body: bytes | bytearray, ctype: str, headers=None):
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        for k, v in (headers or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _json(self, obj, status=HTTPStatus.OK):
        body = json.dumps(obj, allow_nan=False).encode("utf-8")
        self._send(status, body, "application/json")

    def _binary(self, data: bytes | bytearray, info: dict,
                ctype: str = "application/octet-stream"):
        self._send(HTTPStatus.OK, data, ctype,
                   {"X-Rendspace-Info": json.dumps(info, allow_nan=False)})

    def _fail(self, exc: Exception):
        status = _status_of(exc)
        message = " ".join(str(exc).split()) or type(exc).__name__
        self.server.log(f"mix: {int(status)} {self.command} {urlsplit(self.path).path}: {message}")
        self._json({"error": message, "status": int(status)}, status)

    def _check_host(self):
        host = self.headers.get("Host", "")
        if host not in self.server.allowed_hosts:
            raise _Refused(HTTPStatus.FORBIDDEN, f"Host {host!r} is not this server")

    def _body(self):
        ctype = self.headers.get("Content-Type", "").split(";")[0].strip().lower()
        if ctype != "application/json":
            raise _Refused(HTTPStatus.UNSUPPORTED_MEDIA_TYPE,
                           "POST bodies must be Content-Type: application/json")
        length = self.headers.get("Content-Length")
        if length is None:
            raise _Refused(HTTPStatus.LENGTH_REQUIRED, "Content-Length is required")
        try:
            n = int(length)
        except ValueError:
            raise _Refused(HTTPStatus.BAD_REQUEST, "Content-Length is not a number") from None
        if n < 0 or n > MAX_BODY:
            self.close_connection = True
            raise _Refused(HTTPStatus.REQUEST_ENTITY_TOO_LARGE,
                           f"request body of {n} bytes exceeds {MAX_BODY}")
        raw = self.rfile.read(n)
        try:
            return json.loads(raw.decode("utf-8"), parse_constant=_no_constant)
        except (UnicodeDecodeError, ValueError) as exc:
            raise _Refused(HTTPStatus.BAD_REQUEST, f"malformed JSON: {exc}") from None

    def _guard(self, fn):
        try:
            self._check_host()
            fn()
        except (InputError, _Refused) as exc:
            self._fail(exc)
        except (BrokenPipeError, ConnectionResetError):
            self.close_connection = True
        except Exception as exc:  # a bug: report it, keep serving
            self.server.log(f"mix: 500 {self.command} {self.path}: internal error "
                            f"({type(exc).__name__}: {' '.join(str(exc).split())})")
            try:
                self._json({"error": f"internal error ({type(exc).__name__})", "status": 500},
                           HTTPStatus.INTERNAL_SERVER_ERROR)
            except OSError:
                self.close_connection = True

    # --- routes --------------------------------------------------------------------------------
    def do_GET(self):
        self._guard(self._get)

    def do_HEAD(self):
        self._guard(self._get)

    def do_POST(self):
        self._guard(self._post)

    def do_PUT(self):
        self._guard(self._not_allowed)

    do_DELETE = do_PATCH = do_PUT

    def _not_allowed(self):
        raise _Refused(HTTPStatus.METHOD_NOT_ALLOWED, f"{self.command} is not supported")

    def _get(self):
        url = urlsplit(self.path)
        s = self.server.session
        if url.path in _STATIC:
            name, ctype = _STATIC[url.path]
            body = resources.files(__package__).joinpath("static", name).read_bytes()
            self._send(HTTPStatus.OK, body, ctype)
        elif url.path == "/api/space":
            self._json(s.describe())
        elif url.path == "/api/thumbs":
            self._binary(s.thumbnails(), s.thumb_shape())
        elif url.path == "/api/basis":
            q = parse_qs(url.query, strict_parsing=False)
            try:
                level = int(q.get("level", ["0"])[0])
                region = q.get("region")
                region = [int(v) for v in region[0].split(",")] if region else None
            except ValueError:
                raise _Refused(HTTPStatus.BAD_REQUEST, "level and region must be integers") \
                    from None
            data, info = s.basis(level, region)
            self._binary(data, info)
        elif url.path.startswith("/api/"):
            raise _Refused(HTTPStatus.NOT_FOUND if url.path not in _POSTS else
                           HTTPStatus.METHOD_NOT_ALLOWED, f"no GET {url.path}")
        else:
            raise _Refused(HTTPStatus.NOT_FOUND, f"no page {url.path}")

    def _post(self):
        path = urlsplit(self.path).path
        if path not in _POSTS:
            raise _Refused(HTTPStatus.NOT_FOUND, f"no POST {path}")
        obj = self._body()
        s = self.server.session
        if path == "/api/frame":
            data, info = s.frame(obj)
            jpeg = isinstance(obj, dict) and obj.get("format") == "jpeg"
            self._binary(data, info, "image/jpeg" if jpeg else "application/octet-stream")
            return
        result = getattr(s, _POSTS[path])(obj)
        if path in ("/api/save", "/api/export"):
            self.server.log(f"mix: wrote {result['path']}")
        self._json(result)


_POSTS = {"/api/frame": "frame", "/api/resolve": "resolve", "/api/daylight": "daylight",
          "/api/open": "open_look", "/api/save": "save", "/api/export": "export"}


class MixServer(ThreadingHTTPServer):
    """``ThreadingHTTPServer`` bound to ``host:port`` (``port=0``: any free port).

    Parameters
    ----------
    session : MixSession
    host : str, optional
        Address to bind; loopback unless the user says otherwise.
    port : int, optional
    log : callable, optional
        Receives one line per refused request and per file written (default: stderr).
    """

    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, session, *, host: str = "127.0.0.1", port: int = 0, log=None):
        self.session = session
        self._log = log
        self._log_lock = threading.Lock()
        super().__init__((host, port), _Handler)
        h, p = str(self.server_address[0]), int(self.server_address[1])
        shown = f"[{h}]" if ":" in h else h
        self.url = f"http://{shown}:{p}/"
        names = {shown, "localhost", "127.0.0.1", "[::1]"} if h in ("127.0.0.1", "::1") \
            else {shown}
        if h in ("0.0.0.0", "::"):   # bound everywhere on purpose: any Host with this port
            self.allowed_hosts: _AnyHost | set[str] = _AnyHost(p)
        else:
            self.allowed_hosts = {f"{n}:{p}" for n in names}

    def log(self, line: str) -> None:
        with self._log_lock:
            if self._log is not None:
                self._log(line)
            else:
                print(line, file=sys.stderr, flush=True)


class _AnyHost:
    def __init__(self, port):
        self.suffix = f":{port}"

    def __contains__(self, host):
        return isinstance(host, str) and host.endswith(self.suffix)
