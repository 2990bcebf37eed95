"""A small HTTP server for the browser panel (the files of ``web/``), ROS-free.

The Foxglove SDK's server speaks WebSocket only, so the page comes from here: a
``ThreadingHTTPServer`` in a daemon thread that serves the files found in ``web/`` at
start (read into memory once: no path from a request ever reaches the file system) and
``/config.json``, which tells the page the port of the bridge's WebSocket (on the host
the page came from). Every other
path is 404, every method but GET and HEAD 501 (http.server's answer).
"""
from __future__ import annotations

import json
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

WEB_DIR = Path(__file__).resolve().parent / "web"
CONTENT_TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8",
                 ".css": "text/css; charset=utf-8", ".png": "image/png", ".svg": "image/svg+xml"}


def load_files(web_dir: Path = WEB_DIR) -> dict[str, tuple[bytes, str]]:
    """URL path -> (body, content type) for every servable file of ``web_dir``."""
    files = {}
    for path in sorted(web_dir.iterdir()) if web_dir.is_dir() else []:
        kind = CONTENT_TYPES.get(path.suffix)
        if path.is_file() and kind:
            files["/" + path.name] = (path.read_bytes(), kind)
    if "/index.html" not in files:
        raise ValueError(f"the panel's index.html is missing from {web_dir}: reinstall contibot_viz")
    files["/"] = files["/index.html"]
    return files


class PanelServer:
    """Serves the panel on ``host:port`` (port 0: any free port, see ``port``)."""

    def __init__(self, host: str, port: int, ws_port: int, web_dir: Path = WEB_DIR) -> None:
        files = load_files(web_dir)
        files["/config.json"] = (json.dumps({"ws_port": ws_port}).encode(), "application/json")
        # Only the bridge's own WebSocket may be reached from the page, and no other origin.
        policy = (f"default-src 'self'; connect-src 'self' ws://*:{ws_port}; img-src 'self' data:; "
                  "style-src 'self'; script-src 'self'")

        class Handler(BaseHTTPRequestHandler):
            timeout = 10.0                       # a silent connection is dropped

            def do_GET(self) -> None:            # http.server's names
                self._answer(with_body=True)

            def do_HEAD(self) -> None:
                self._answer(with_body=False)

            def _answer(self, with_body: bool) -> None:
                entry = files.get(self.path.split("?", 1)[0])
                if entry is None:
                    self.send_error(404, "not part of the contibot panel")
                    return
                body, kind = entry
                self.send_response(200)
                self.send_header("Content-Type", kind)
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "no-store")
                self.send_header("Content-Security-Policy", policy)
                self.end_headers()
                if with_body:
                    self.wfile.write(body)

            def log_message(self, format: str, *args) -> None:
                pass                              # requests are not worth a log line

        try:
            self._httpd = ThreadingHTTPServer((host, port), Handler)
        except OSError as exc:
            raise ValueError(f"the panel cannot listen on {host}:{port}: {exc.strerror or exc}; "
                             "choose another panel_port") from None
        self._httpd.daemon_threads = True
        self.port: int = self._httpd.server_address[1]
        self._thread = threading.Thread(target=self._httpd.serve_forever, name="panel-http",
                                        daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        if self._thread.is_alive():
            self._httpd.shutdown()
            self._thread.join(timeout=2.0)
        self._httpd.server_close()
