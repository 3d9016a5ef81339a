"""`explore(maps)`: serve the explorer's page on a local port, from a notebook (a background thread) or the
command (the calling thread, until Ctrl-C).

The server is Bokeh's (tornado): it serves the page, Bokeh's own scripts from the installed bokeh package and
its websocket, nothing else: no file route, no path from the browser.  Requests are bounded (body and
websocket message sizes; runs and videos in flight, `spong_mj.explorer.cells`).
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import errno
import html
import logging
import signal
import threading
from typing import TYPE_CHECKING, Sequence

from spong_mj.core.errors import InputError
from spong_mj.core.options import Option, check_keywords, declare
from spong_mj.explorer.cells import CellRunner
from spong_mj.explorer.links import View, view_from_query
from spong_mj.explorer.views import MAX_RUNS, TITLE, Map, open_maps

if TYPE_CHECKING:
    from spong_mj.explorer.page import Page

MAX_BODY_BYTES = 64 * 1024  # an HTTP request's body (the page sends none)
MAX_MESSAGE_BYTES = 1024 * 1024  # a websocket message from the page (clicks, selections: a few hundred bytes)
PAGE_BUNDLES = ("bokeh", "bokeh-widgets")  # BokehJS and its widgets (the selects, the button): no tables, WebGL, MathJax
log = logging.getLogger(__name__)


class Explorer:
    """A running explorer: its `url`, `stop()`; in a notebook it shows the page inline (an iframe)."""

    def __init__(self, maps: list[Map], *, host: str, port: int, video: bool):
        from bokeh.server.util import bind_sockets

        if not isinstance(host, str) or not host:  # tornado would listen on every interface for ""
            raise InputError(f"host must be an address (text), got {host!r}", options=("host",))
        self.maps = maps
        try:
            self._sockets, self.port = bind_sockets(host, port)
        except OSError as error:
            if error.errno == errno.EADDRINUSE:
                raise InputError(f"port {port} on {host} is busy (another program listens there); 0 picks a free one",
                                 options=("port",)) from None
            raise InputError(f"cannot listen on {host}:{port}: {error.strerror or error}", options=("host",)) from None
        self.host = host
        self.url = f"http://{host if ':' not in host else f'[{host}]'}:{self.port}/"
        self.runner = CellRunner(maps, video=video)
        self._builder = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="spong_mj-page")  # tabs' pages
        self._server = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None

    def _make_server(self):
        from bokeh.application import Application
        from bokeh.application.handlers.function import FunctionHandler
        from bokeh.events import DocumentReady
        from bokeh.models import Div
        from bokeh.server.server import BaseServer
        from bokeh.server.tornado import BokehTornado
        from tornado.httpserver import HTTPServer
        from tornado.ioloop import IOLoop

        def make_document(doc) -> None:
            """The tab's document: its page's models built on a worker thread while the page's HTML goes out and
            the browser loads and runs Bokeh's scripts (served by this loop), attached once built, before the
            browser asks for them (its first message waits for the attach)."""
            arguments = doc.session_context.request.arguments if doc.session_context else {}
            view = view_from_query(arguments, self.maps, MAX_RUNS)
            doc.title = TITLE
            built = self._builder.submit(build_page, self.maps, self.runner, view)

            async def attach():  # under the document's lock: the browser's first message waits for it
                try:
                    page = await asyncio.wrap_future(built)
                except Exception as error:  # noqa: BLE001 (a bug: the tab says so in one line, the log has the rest)
                    log.exception("spong_mj.explore: the page could not be built")
                    doc.add_root(Div(text=f"the page could not be built: {html.escape(str(error))}",
                                     styles={"color": "#b00020"}))
                    return
                page.attach(doc)

            doc.add_next_tick_callback(attach)
            doc.on_event(DocumentReady, lambda _event: self.runner.prime())  # the page shown: warm the first click

        class Tornado(BokehTornado):
            def resources(self, absolute_url=None):
                """Bokeh's scripts of the page's models only (Bokeh's server sends all five bundles, 4.3 MB)."""
                every = super().resources(absolute_url)
                return every.clone(components=[c for c in every.components if c in PAGE_BUNDLES])

        origins = {f"{self.host}:{self.port}", f"localhost:{self.port}", f"127.0.0.1:{self.port}"}
        app = Tornado({"/": Application(FunctionHandler(make_document))}, extra_websocket_origins=sorted(origins),
                      websocket_max_message_size_bytes=MAX_MESSAGE_BYTES)
        http = HTTPServer(app, max_body_size=MAX_BODY_BYTES, max_buffer_size=MAX_BODY_BYTES)
        http.add_sockets(self._sockets)
        self._server = BaseServer(IOLoop.current(), app, http)
        self._server.start()

    def serve_forever(self, ready=lambda explorer: None) -> None:
        """Serve on the calling (main) thread until Ctrl-C or SIGTERM, then stop cleanly and raise
        KeyboardInterrupt (the signal handlers are the loop's while it serves, restored after); ready(self) is
        called once it listens."""
        self._loop = asyncio.new_event_loop()
        asyncio.set_event_loop(self._loop)
        stopped = []
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._loop.add_signal_handler(sig, lambda: (stopped.append(True), self._loop.stop()))
        try:
            self._make_server()
            ready(self)
            self._loop.run_forever()
        finally:
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._loop.remove_signal_handler(sig)
            self._shutdown()
        if stopped:
            raise KeyboardInterrupt

    def start(self) -> "Explorer":
        """Serve on a background thread (a notebook's way); returns once the server listens (raising what kept
        it from starting)."""
        ready, failed = threading.Event(), []

        def serve():
            self._loop = asyncio.new_event_loop()
            asyncio.set_event_loop(self._loop)
            try:
                self._make_server()
            except BaseException as error:  # noqa: BLE001 (raised again by start, on the caller's thread)
                failed.append(error)
                self._shutdown()
                return
            finally:
                ready.set()
            try:
                self._loop.run_forever()
            finally:
                self._shutdown()

        self._thread = threading.Thread(target=serve, name="spong_mj-explorer", daemon=True)
        self._thread.start()
        ready.wait()
        if failed:
            self._thread = None
            raise failed[0]
        return self

    def _shutdown(self) -> None:
        if self._server is not None:
            self._server.stop()
            self._server.unlisten()
            self._server = None
        self.runner.close()
        self._builder.shutdown(wait=False, cancel_futures=True)
        if self._loop is not None and not self._loop.is_closed():
            self._loop.close()

    def stop(self) -> None:
        """Stop serving (the page's tabs lose their connection)."""
        if self._loop is not None and self._thread is not None:
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(10)
            self._thread = None

    def _repr_html_(self) -> str:
        return f'<iframe src="{self.url}" width="100%" height="1000" style="border:0"></iframe>' \
               f'<p><a href="{self.url}" target="_blank">{self.url}</a></p>'

    def __repr__(self) -> str:
        return f"Explorer({', '.join(m.name for m in self.maps)} at {self.url})"


def build_page(maps: list[Map], runner: CellRunner, view: View) -> Page:
    """A tab's Page, on the worker thread (the page module's import, Bokeh's plotting, is left out of the command's
    start)."""
    from spong_mj.explorer.page import Page

    return Page(maps, runner, view)


@declare(
    host=Option("address to listen on (127.0.0.1: this machine only)", kind="text"),
    port=Option("port to listen on (0: a free one, printed)", kind="whole", minimum=0, maximum=65535),
    video=Option("render a video of each clicked cell (off-screen, on a worker thread)", kind="switch", cli=False),
)
def explore(maps, *, host: str = "127.0.0.1", port: int = 0, video: bool = True) -> Explorer:
    """Explore gain maps (or score maps) in the browser: returns a running `Explorer` (its `url`; a notebook
    shows the page inline).  maps: a path or Dataset (gain_map, open_map), or a sequence of them (two: side by
    side or their difference).  A map that cannot be read is refused before the server starts."""
    values = check_keywords(explore, "explore", port=port)
    return Explorer(open_maps(as_sources(maps)), host=host, port=values["port"], video=bool(video)).start()


def as_sources(maps) -> list:
    """One map or a sequence of maps as a list."""
    if isinstance(maps, (list, tuple)):
        return list(maps)
    return [maps]


def serve(sources: Sequence, *, host: str, port: int, video: bool, ready=lambda explorer: None) -> None:
    """The command's way: open the maps, listen, call ready(explorer), serve until Ctrl-C."""
    explorer = Explorer(open_maps(list(sources)), host=host, port=port, video=video)
    explorer.serve_forever(ready)
