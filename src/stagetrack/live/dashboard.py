"""The web dashboard of a live service: FastAPI, server-sent events and one static page (no build step).

``GET /`` is the page (``live/static/``); ``GET /api/stations`` the stations with their tasks'
step sequences; ``GET /api/states`` every station's current state; ``GET /events`` a stream of
server-sent events, one ``state`` event whenever a station's state, input or staleness changes
(checked every ``POLL_S`` seconds). The server runs in a thread of the service's process and
reads the stations directly, so the page shows every frame's input even when states are
published on change only.
"""

from __future__ import annotations

import asyncio
import json
import socket
import threading
import time
from importlib import resources
from typing import Any

from fastapi import FastAPI, Request
from fastapi.responses import FileResponse, StreamingResponse
from fastapi.staticfiles import StaticFiles

from stagetrack.errors import DataError
from stagetrack.live.config import host_port

POLL_S = 0.2
STATIC = resources.files("stagetrack") / "live" / "static"


def station_info(station) -> dict[str, Any]:
    """What the page needs once per station: its task's steps and its tracker."""
    task = station.task
    return {
        "station": station.name,
        "task": task.name,
        "title": task.title or task.name,
        "tracker": station.tracker.name,
        "fps": task.fps,
        "steps": [task.action_names[a] for a in task.step_actions],
    }


def station_view(station) -> dict[str, Any]:
    """The station's current state with its recent input actions (runs of ``[name, frames]``)."""
    return station.current().model_dump() | {"recent_actions": station.recent_actions(), "counts": dict(station.counts)}


def create_app(service, stopping: threading.Event):
    """The FastAPI application of ``service``'s dashboard; event streams end when ``stopping`` is set."""
    app = FastAPI(title="stagetrack live", docs_url=None, redoc_url=None)
    app.mount("/static", StaticFiles(directory=str(STATIC)), name="static")

    @app.get("/", include_in_schema=False)
    def page() -> FileResponse:
        """The dashboard page."""
        return FileResponse(str(STATIC / "index.html"))

    @app.get("/api/stations")
    def stations() -> list[dict[str, Any]]:
        """What the page needs of every station: its task's steps and its tracker."""
        return [station_info(s) for s in service.stations.values()]

    @app.get("/api/states")
    def states() -> dict[str, dict[str, Any]]:
        """Every station's current state, by station name."""
        return {name: station_view(s) for name, s in service.stations.items()}

    @app.get("/events")
    async def events(request: Request) -> StreamingResponse:
        """Server-sent events: a station's state whenever it changes."""
        return StreamingResponse(_changes(service, request, stopping), media_type="text/event-stream",
                                 headers={"Cache-Control": "no-cache"})

    return app


async def _changes(service, request, stopping: threading.Event):
    sent: dict[str, tuple] = {}
    while not stopping.is_set() and not await request.is_disconnected():
        for name, station in service.stations.items():
            version = (station.seq, station.frames, station.stale, station.frame)
            if sent.get(name) != version:
                sent[name] = version
                yield f"event: state\ndata: {json.dumps(station_view(station))}\n\n"
        await asyncio.sleep(POLL_S)


class DashboardServer:
    """The dashboard of ``service`` served by uvicorn at ``address`` (``HOST:PORT``; port 0: a free one) in a background thread."""

    def __init__(self, service, address: str) -> None:
        import uvicorn

        try:
            self._host, self._port = host_port(address)
        except ValueError as error:
            raise DataError(f"dashboard {address!r}: {error}") from None
        self.address = address
        self._stopping = threading.Event()
        config = uvicorn.Config(create_app(service, self._stopping), log_level="warning", timeout_graceful_shutdown=2)
        self._server = uvicorn.Server(config)
        self._socket: socket.socket | None = None
        self._thread = threading.Thread(target=self._serve, name="stagetrack-dashboard", daemon=True)

    def _serve(self) -> None:
        try:
            self._server.run(sockets=[self._socket])
        except SystemExit:
            # uvicorn exits when it cannot start; start() sees the thread end and says so in one line.
            pass

    def start(self, timeout_s: float = 10.0) -> DashboardServer:
        """Start serving; a DataError if the port cannot be bound or the server is not up within ``timeout_s``."""
        # Bound here rather than by uvicorn: a port in use is then one line (uvicorn logs it, then exits),
        # and the port that port 0 chose is known.
        try:
            family = socket.getaddrinfo(self._host, self._port, type=socket.SOCK_STREAM)[0][0]
            self._socket = socket.create_server((self._host, self._port), family=family)
        except OSError as error:
            raise DataError(f"dashboard {self.address}: cannot listen: {error.strerror or error}") from None
        self._thread.start()
        deadline = time.monotonic() + timeout_s
        while not self._server.started:
            if not self._thread.is_alive() or time.monotonic() > deadline:
                self.close()
                raise DataError(f"dashboard {self.address}: the web server did not start")
            time.sleep(0.02)
        return self

    @property
    def url(self) -> str:
        """The page's address once started, with the port actually bound (the one chosen for port 0)."""
        host = f"[{self._host}]" if ":" in self._host else self._host  # an IPv6 address goes in brackets in a URL
        return f"http://{host}:{self._socket.getsockname()[1]}/"

    def close(self) -> None:
        """End the event streams and stop the server."""
        self._stopping.set()
        self._server.should_exit = True
        if self._thread.is_alive():
            self._thread.join(timeout=5)
        if self._socket is not None:
            self._socket.close()
