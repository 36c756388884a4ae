"""The embedded site broker: amqtt (a maintained Python MQTT broker) in a thread of its own.

For a site without a broker: the site laptop runs it (`python -m app broker`, or the site map
form's "Run the site broker here"), and every roller publishes to mqtt://LAPTOP:PORT. It keeps
its sessions in memory only, so it is restarted between jobs, not during one.
"""

from __future__ import annotations

import asyncio
import logging
import threading
from typing import Any

from app.core.site.messages import SiteError

log = logging.getLogger(__name__)


def amqtt_config(port: int, bind: str = "0.0.0.0") -> dict:
    return {
        "listeners": {"default": {"type": "tcp", "bind": f"{bind}:{int(port)}"}},
        "plugins": {"amqtt.plugins.authentication.AnonymousAuthPlugin": {"allow_anonymous": True}},
    }


class EmbeddedBroker:
    """`EmbeddedBroker(port).start()` ... `.stop()`; SiteError when it cannot listen."""

    def __init__(self, port: int = 1883, bind: str = "0.0.0.0") -> None:
        self.port = int(port)
        self.bind = bind
        self._loop: asyncio.AbstractEventLoop | None = None
        self._broker: Any = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None

    @property
    def url(self) -> str:
        host = "127.0.0.1" if self.bind in ("0.0.0.0", "") else self.bind
        return f"mqtt://{host}:{self.port}"

    def start(self, timeout_s: float = 10.0) -> EmbeddedBroker:
        try:
            import amqtt.broker  # noqa: F401
        except ImportError as exc:
            raise SiteError(
                "The embedded broker (amqtt) is not installed; run Mosquitto instead."
            ) from exc
        self._thread = threading.Thread(target=self._main, name="embedded-broker", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout_s):
            raise SiteError(f"The embedded broker did not start within {timeout_s:g} s.")
        if self._error is not None:
            raise SiteError(
                f"The embedded broker cannot listen on {self.bind}:{self.port}: {self._error}"
            )
        return self

    def _main(self) -> None:
        from amqtt.broker import Broker

        loop = asyncio.new_event_loop()
        self._loop = loop
        asyncio.set_event_loop(loop)
        try:
            self._broker = Broker(amqtt_config(self.port, self.bind), loop=loop)
            loop.run_until_complete(self._broker.start())
        except BaseException as exc:  # noqa: BLE001 - reported to start()'s caller
            self._error = exc
            self._ready.set()
            loop.close()
            return
        self._ready.set()
        try:
            loop.run_forever()
        finally:
            try:
                loop.run_until_complete(self._broker.shutdown())
            except Exception as exc:  # noqa: BLE001 - shutting down anyway
                log.warning("embedded broker shutdown: %s", exc)
            loop.close()

    def stop(self) -> None:
        if self._loop is not None and self._thread is not None and self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(timeout=10)
        self._thread = None

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()
