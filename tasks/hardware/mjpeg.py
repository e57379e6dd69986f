"""Camera frames as MJPEG over HTTP, the way IP cameras and `mjpg-streamer` serve them (`cv2.VideoCapture` reads it).

    store = FrameStore(lock)                 # the producer publishes BGR frames by view name
    server = MjpegServer(store, port=0)      # http://127.0.0.1:PORT/<view>.mjpg (stream), /<view>.jpg (one frame)

A stream part goes out every `period_s`: the newest published frame, repeated while nothing changes (a camera keeps
sending). Frames are taken under the producer's lock, so no part shows the world half-way through an update.
"""

from __future__ import annotations

import http.server
import logging
import threading
import time
from typing import Any

import cv2
import numpy as np

log = logging.getLogger(__name__)

BOUNDARY = "robosapienframe"


JPEG_QUALITY = 90  # the stream's JPEG quality: a webcam's MJPEG is of this order


class FrameStore:
    """The newest JPEG of each view; `lock` is the producer's (the emulator's), held while the world changes."""

    def __init__(self, lock: Any = None, *, quality: int = JPEG_QUALITY) -> None:
        self._cond = threading.Condition(lock if lock is not None else threading.RLock())
        self._jpegs: dict[str, bytes] = {}
        self.quality = quality
        self.version = 0

    def publish(self, frames: dict[str, np.ndarray]) -> None:
        """Encode and publish BGR frames (call it with the world unchanged, e.g. holding the lock)."""
        encoded = {}
        for name, frame in frames.items():
            ok, jpeg = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, self.quality])
            if not ok:
                raise ValueError(f"view {name!r}: the frame could not be encoded")
            encoded[name] = jpeg.tobytes()
        with self._cond:
            self._jpegs.update(encoded)
            self.version += 1
            self._cond.notify_all()

    def get(self, name: str, timeout: float = 5.0) -> bytes | None:
        """The newest frame of `name`, waiting up to `timeout` for the first one; None if there is none."""
        with self._cond:
            self._cond.wait_for(lambda: name in self._jpegs, timeout)
            return self._jpegs.get(name)

    @property
    def views(self) -> list[str]:
        with self._cond:
            return sorted(self._jpegs)


class MjpegServer:
    """HTTP on a loopback port serving a FrameStore's views; `url(view)` is a view's stream address."""

    def __init__(self, store: FrameStore, host: str = "127.0.0.1", port: int = 0, *, period_s: float = 0.1) -> None:
        self.store, self.period_s = store, period_s
        self._stop = threading.Event()
        server = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self) -> None:  # noqa: N802 - the http.server API
                server._serve(self)

            def log_message(self, format: str, *args: Any) -> None:
                log.debug("mjpeg: " + format, *args)

        self._httpd = http.server.ThreadingHTTPServer((host, port), Handler)
        self._httpd.daemon_threads = True
        self.address = self._httpd.server_address[:2]
        self._thread: threading.Thread | None = None

    def url(self, view: str, *, still: bool = False) -> str:
        return f"http://{self.address[0]}:{self.address[1]}/{view}.{'jpg' if still else 'mjpg'}"

    def _serve(self, req: http.server.BaseHTTPRequestHandler) -> None:
        name, _, kind = req.path.lstrip("/").partition(".")
        jpeg = self.store.get(name, timeout=5.0) if kind in ("mjpg", "jpg") else None
        if jpeg is None:
            req.send_error(404, f"no view {req.path!r}; try {', '.join(f'/{v}.mjpg' for v in self.store.views)}")
            return
        req.send_response(200)
        req.send_header("Cache-Control", "no-store")
        if kind == "jpg":
            req.send_header("Content-Type", "image/jpeg")
            req.send_header("Content-Length", str(len(jpeg)))
            req.end_headers()
            req.wfile.write(jpeg)
            return
        req.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
        req.end_headers()
        try:
            while not self._stop.is_set():
                head = f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\nContent-Length: {len(jpeg)}\r\n\r\n".encode()
                req.wfile.write(head + jpeg + b"\r\n")
                req.wfile.flush()
                time.sleep(self.period_s)
                jpeg = self.store.get(name) or jpeg
        except (BrokenPipeError, ConnectionResetError, OSError):
            pass  # the client went away

    def start(self) -> MjpegServer:
        self._thread = threading.Thread(target=self._httpd.serve_forever, name="mjpeg", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving: open streams end (a client sees the stream stop)."""
        self._stop.set()
        self._httpd.shutdown()
        self._httpd.server_close()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def __enter__(self) -> MjpegServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
