"""``cachecons view``: replay a trial (or watch a running one) in the browser.

``cachecons view RUN_DIR`` serves one page on a local port (127.0.0.1 by
default) and opens the browser; ``--export OUT.html`` writes the same page as
one self-contained file instead (data and code inside; it needs no network).

The page (``index.html``, ``viewer.css`` and ``viewer.js`` beside this module:
HTML, CSS and JavaScript on a canvas, no libraries) draws the arena to scale,
the pucks in the simulator's display colours, each robot with its heading and
its carried puck, and each robot's cache points (squares in the colour they
belong to, edged in the robot's colour); beside it, PC against step with a
cursor at the shown step, the trial's STC, TWC and final PC, and the config.
It replays the trial's trace (``trace/``, every ``outputs.trace_every``
steps, see :mod:`tools.viewer.trace`); a trial directory without one replays
``robots.csv`` and ``pucks.csv`` at the metric interval.  Served against a
running trial the page polls the server and follows the files as they grow.

The server answers GET and HEAD only, and only these paths:

``/``, ``/viewer.js``, ``/viewer.css``
    the page;
``/api/trial``
    the trial as JSON: config, summary, status, PC curve, the scene, and how
    many frames there are (see :func:`tools.viewer.source.trial_info`);
``/api/frames?start=I``
    frames ``I`` onwards (see :func:`tools.viewer.export.frames_payload`);
``/files/PATH``
    a file of the trial directory, read-only.  A path that leaves the
    directory (``..``, an absolute path, an encoded ``%2e%2e``, a symlink
    pointing out) or names anything but a regular file gets 404.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import http.server
import ipaddress
import json
import logging
import socket
import socketserver
import threading
import urllib.parse
from pathlib import Path
from typing import Any

from tools.viewer.export import VIEWER_DIR, export_html, frames_payload, page_html
from tools.viewer.source import TrialSource, ViewError

log = logging.getLogger(__name__)

DEFAULT_PORT = 8765
"""The port ``cachecons view`` serves on unless told otherwise."""
_STATIC = {
    "/viewer.js": ("viewer.js", "text/javascript; charset=utf-8"),
    "/viewer.css": ("viewer.css", "text/css; charset=utf-8"),
}
_CSP = (
    "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
    "connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'"
)


def resolve_trial_file(root: Path, raw: str) -> Path | None:
    """The file that ``/files/<raw>`` names inside ``root``, or None (404).

    ``raw`` is the URL path after ``/files/``, still percent-encoded; it is
    decoded once.  Refused: empty parts, ``.`` and ``..``, absolute paths,
    backslashes, NUL, anything that resolves (symlinks followed) outside
    ``root``, and anything but a regular file.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     root = Path(d)
    ...     _ = (root / "metrics.csv").write_text("step,pc\\n")
    ...     inside = resolve_trial_file(root, "metrics.csv") == (root / "metrics.csv").resolve()
    ...     outside = [resolve_trial_file(root, p) for p in ("../x", "%2e%2e/x", "/etc/passwd")]
    >>> inside, outside
    (True, [None, None, None])
    """
    rel = urllib.parse.unquote(raw, errors="strict")
    if not rel or "\x00" in rel or "\\" in rel or rel.startswith("/"):
        return None
    parts = rel.split("/")
    if any(p in ("", ".", "..") for p in parts):
        return None
    base = root.resolve()
    try:
        real = base.joinpath(*parts).resolve(strict=True)
    except (OSError, RuntimeError):
        return None
    if not real.is_relative_to(base) or not real.is_file():
        return None
    return real


def _is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


class _Handler(http.server.BaseHTTPRequestHandler):
    server: ViewServer
    protocol_version = "HTTP/1.1"
    server_version = "cachecons-view"
    sys_version = ""

    def log_message(self, format: str, *args: Any) -> None:
        log.debug("%s %s", self.address_string(), format % args)

    def do_HEAD(self) -> None:
        self._answer(head=True)

    def do_GET(self) -> None:
        self._answer(head=False)

    def _refuse(self) -> None:
        self._send(
            405, b"read-only: GET and HEAD only\n", "text/plain", extra={"Allow": "GET, HEAD"}
        )

    do_POST = do_PUT = do_DELETE = do_PATCH = do_OPTIONS = _refuse

    def _send(
        self,
        code: int,
        body: bytes,
        ctype: str,
        *,
        head: bool = False,
        extra: dict[str, str] | None = None,
    ) -> None:
        self.send_response(code)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Referrer-Policy", "no-referrer")
        for k, v in (extra or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if not head:
            self.wfile.write(body)

    def _not_found(self, head: bool) -> None:
        self._send(404, b"not found\n", "text/plain; charset=utf-8", head=head)

    def _json(self, obj: Any, head: bool) -> None:
        body = json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()
        self._send(200, body, "application/json", head=head)

    def _answer(self, *, head: bool) -> None:
        if not self.server.host_allowed(self.headers.get("Host", "")):
            self._send(421, b"unexpected Host header\n", "text/plain", head=head)
            return
        url = urllib.parse.urlsplit(self.path)
        path = url.path
        try:
            if path in ("/", "/index.html"):
                body = page_html().encode()
                self._send(
                    200,
                    body,
                    "text/html; charset=utf-8",
                    head=head,
                    extra={"Content-Security-Policy": _CSP},
                )
            elif path in _STATIC:
                name, ctype = _STATIC[path]
                self._send(200, (VIEWER_DIR / name).read_bytes(), ctype, head=head)
            elif path == "/api/trial":
                self._json(self.server.source.snapshot()[0], head)
            elif path == "/api/frames":
                query = urllib.parse.parse_qs(url.query)
                try:
                    start = int(query.get("start", ["0"])[0])
                except ValueError:
                    self._send(400, b"start must be an integer\n", "text/plain", head=head)
                    return
                info, frames = self.server.source.snapshot()
                gen = info["frames"]["generation"]
                self._json(frames_payload(frames, start, generation=gen), head)
            elif path.startswith("/files/"):
                try:
                    real = resolve_trial_file(self.server.source.dir, path[len("/files/") :])
                except UnicodeDecodeError:
                    real = None
                if real is None:
                    self._not_found(head)
                    return
                ctype = {
                    ".csv": "text/csv; charset=utf-8",
                    ".json": "application/json",
                    ".yaml": "text/plain; charset=utf-8",
                    ".png": "image/png",
                    ".mp4": "video/mp4",
                }.get(real.suffix, "application/octet-stream")
                self._send(200, real.read_bytes(), ctype, head=head)
            elif path == "/favicon.ico":
                self._send(204, b"", "image/x-icon", head=head)
            else:
                self._not_found(head)
        except (BrokenPipeError, ConnectionResetError):
            pass
        except Exception as e:  # a bug or a file that changed shape: say so, keep serving
            log.exception("%s: %s", self.path, e)
            self._send(500, f"{type(e).__name__}: {e}\n".encode(), "text/plain", head=head)


class ViewServer(http.server.ThreadingHTTPServer):
    """The viewer's HTTP server for one trial directory (see the module docstring)."""

    daemon_threads = True

    def __init__(self, source: TrialSource, host: str, port: int) -> None:
        self.source = source
        self.host = host
        if ":" in host:
            self.address_family = socket.AF_INET6
        try:
            super().__init__((host, port), _Handler)
        except OSError as e:
            if e.errno == errno.EADDRINUSE:
                raise ViewError(
                    f"port {port} on {host} is in use (another viewer, or another program); "
                    f"choose a free one with --port, e.g. --port {port + 1}, or --port 0 for any"
                ) from None
            if e.errno == errno.EACCES:
                raise ViewError(
                    f"port {port} on {host}: permission denied; "
                    "choose a port above 1023 with --port"
                ) from None
            raise ViewError(f"cannot serve on {host} port {port}: {e.strerror}") from None

    def server_bind(self) -> None:
        # HTTPServer.server_bind looks the host's name up (getfqdn): no need, and slow offline
        socketserver.TCPServer.server_bind(self)
        self.server_name = self.host
        self.server_port = self.server_address[1]

    @property
    def port(self) -> int:
        return int(self.server_address[1])

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    def host_allowed(self, header: str) -> bool:
        """On a loopback address, only a loopback Host (a guard against DNS rebinding)."""
        if not _is_loopback(self.host):
            return True
        name = header.rsplit(":", 1)[0] if not header.endswith("]") else header
        name = name.strip("[]").lower()
        return _is_loopback(name)


def make_server(
    run_dir: str | Path, *, host: str = "127.0.0.1", port: int = DEFAULT_PORT
) -> ViewServer:
    """A :class:`ViewServer` for ``run_dir``, bound but not yet serving.

    Raises :class:`ViewError` for a directory that is not a trial, or a port
    that is in use."""
    return ViewServer(TrialSource(run_dir), host, port)


@contextlib.contextmanager
def serving(run_dir: str | Path, *, host: str = "127.0.0.1", port: int = 0):
    """Serve ``run_dir`` in a background thread for the ``with`` block; yields the server."""
    server = make_server(run_dir, host=host, port=port)
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.1})
    thread.daemon = True
    thread.start()
    try:
        yield server
    finally:
        server.shutdown()
        server.server_close()
        thread.join(timeout=5)


# --------------------------------------------------------------------------- command line


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "view",
        help="replay a trial in the browser (or export it as one HTML file)",
        description="Serve the view of one trial directory on a local port and open the "
        "browser, or write it as one self-contained HTML file with --export.",
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="a trial's results directory")
    p.add_argument(
        "--port",
        type=int,
        default=DEFAULT_PORT,
        help=f"port to serve on (default {DEFAULT_PORT}; 0: any free one)",
    )
    p.add_argument(
        "--host", default="127.0.0.1", help="address to bind (default 127.0.0.1: this machine only)"
    )
    p.add_argument("--no-browser", action="store_true", help="do not open a browser")
    p.add_argument(
        "--export", metavar="OUT.html", help="write one self-contained HTML file instead of serving"
    )
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    if args.export:
        out = export_html(args.run_dir, args.export)
        print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB): open it in any browser")
        return 0
    if not 0 <= args.port <= 65535:
        raise ViewError(f"--port must be in 0..65535, got {args.port}")
    server = make_server(args.run_dir, host=args.host, port=args.port)
    if not _is_loopback(args.host):
        log.warning("serving on %s: anyone who can reach this machine can see the trial", args.host)
    print(f"serving {args.run_dir} at {server.url} (Ctrl-C stops)", flush=True)
    if not args.no_browser:
        import webbrowser

        webbrowser.open(server.url)
    try:
        server.serve_forever(poll_interval=0.25)
    except KeyboardInterrupt:
        print("stopped")
    finally:
        server.server_close()
    return 0


__all__ = [
    "DEFAULT_PORT",
    "ViewServer",
    "make_server",
    "resolve_trial_file",
    "serving",
]
