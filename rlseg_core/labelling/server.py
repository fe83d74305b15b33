"""The labeller's local web server: one page, no external assets, loopback only.

Routes (``<i>`` is a frame's index in :attr:`LabelSession.frame_ids`):

- ``GET /``: the page (``page.html``);
- ``GET /api/state``: frames, classes and their colours, progress;
- ``GET /api/frames/<i>/rgb.png``, ``.../regions.png``, ``.../label.png``: the frame's colour
  image, superpixel ids and current label map at the working width;
- ``POST /api/frames/<i>``: ``{"edits": {region: class id}}``, saved at once.

Requests must name this server as their ``Host`` (and ``Origin``, when they carry one), so a
page of another site cannot reach it through the browser (DNS rebinding).
"""

from __future__ import annotations

import json
import logging
import re
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from urllib.parse import urlsplit

from rlseg_core.errors import RlsegError
from rlseg_core.labelling.session import LabelSession

log = logging.getLogger(__name__)

#: Hosts the server binds to: the loopback interface only.
LOOPBACK = ("127.0.0.1", "localhost", "::1")

#: Largest request body accepted (a frame's edits).
MAX_BODY = 1 << 20

_FRAME = re.compile(r"^/api/frames/(\d+)(?:/(rgb|regions|label)\.png)?$")


def make_server(session: LabelSession, host: str = "127.0.0.1", port: int = 0):
    """A :class:`ThreadingHTTPServer` serving ``session`` on ``host:port`` (0: a free port),
    not yet serving; ``server.url`` is its address."""
    if host not in LOOPBACK:
        raise RlsegError(f"the labeller serves on the loopback interface only, not '{host}'")
    page = resources.files("rlseg_core.labelling").joinpath("page.html").read_bytes()

    class Handler(_Handler):
        pass

    Handler.session, Handler.page = session, page
    server = ThreadingHTTPServer((host, port), Handler)
    shown = f"[{host}]" if ":" in host else host
    server.url = f"http://{shown}:{server.server_address[1]}/"
    Handler.allowed = {f"{h}:{server.server_address[1]}" for h in (shown, "localhost", "127.0.0.1")}
    return server


class _Handler(BaseHTTPRequestHandler):
    session: LabelSession
    page: bytes
    allowed: set[str]

    def log_message(self, format, *args):  # noqa: A002 (the base class's name)
        log.debug("%s %s", self.address_string(), format % args)

    def _trusted(self) -> bool:
        host = self.headers.get("Host", "")
        origin = self.headers.get("Origin")
        if host not in self.allowed or (
            origin is not None and origin.split("//", 1)[-1] not in self.allowed
        ):
            self._send(HTTPStatus.FORBIDDEN, b"not this server's page", "text/plain")
            return False
        return True

    def _send(self, status, body: bytes, kind: str) -> None:
        self.send_response(status)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.end_headers()
        self.wfile.write(body)

    def _json(self, obj, status=HTTPStatus.OK) -> None:
        self._send(status, json.dumps(obj).encode(), "application/json")

    def _frame_id(self, index: str) -> str | None:
        frames = self.session.frame_ids
        if int(index) >= len(frames):
            self._json({"error": f"no frame {index}"}, HTTPStatus.NOT_FOUND)
            return None
        return frames[int(index)]

    def do_GET(self):  # noqa: N802 (http.server's name)
        if not self._trusted():
            return
        path = urlsplit(self.path).path  # the page adds a query to refetch saved labels
        if path == "/":
            return self._send(HTTPStatus.OK, self.page, "text/html; charset=utf-8")
        if path == "/api/state":
            return self._json(self.session.state())
        match = _FRAME.match(path)
        if not match or not match.group(2):
            return self._json({"error": "not found"}, HTTPStatus.NOT_FOUND)
        frame_id = self._frame_id(match.group(1))
        if frame_id is None:
            return
        try:
            image = {
                "rgb": self.session.rgb_png,
                "regions": self.session.regions_png,
                "label": self.session.label_png,
            }[match.group(2)](frame_id)
        except RlsegError as exc:
            return self._json({"error": str(exc)}, HTTPStatus.UNPROCESSABLE_ENTITY)
        self._send(HTTPStatus.OK, image, "image/png")

    def do_POST(self):  # noqa: N802 (http.server's name)
        if not self._trusted():
            return
        match = _FRAME.match(urlsplit(self.path).path)
        if not match or match.group(2):
            return self._json({"error": "not found"}, HTTPStatus.NOT_FOUND)
        frame_id = self._frame_id(match.group(1))
        if frame_id is None:
            return
        length = self.headers.get("Content-Length", "")
        if not length.isdigit() or int(length) > MAX_BODY:
            return self._json({"error": "body too large"}, HTTPStatus.REQUEST_ENTITY_TOO_LARGE)
        try:
            body = json.loads(self.rfile.read(int(length)) or b"{}")
            edits = body.get("edits") if isinstance(body, dict) else None
            changed = self.session.save(frame_id, edits)
        except (ValueError, RlsegError) as exc:
            return self._json({"error": str(exc)}, HTTPStatus.BAD_REQUEST)
        self._json({"frame": frame_id, "changed_pixels": changed})
