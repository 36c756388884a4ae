"""The broker connection: address, login and TLS, and a thread that keeps the link up.

`BrokerConfig.parse("mqtt://HOST:PORT")` (or ``mqtts://`` for TLS) gives the address. A `Link`
owns one paho-mqtt client with a fixed client id and a persistent session (MQTT 3.1.1,
``clean_session=False``), runs its network loop in a thread of its own and reconnects with a
short back-off. What went wrong is kept in words in `problem` (the broker refusing the login, a
TLS certificate error, an unreachable broker) for the forms and the command line; nothing here
raises into the caller's thread, so a broken link never stops the local job.
"""

from __future__ import annotations

import logging
import ssl
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit

from app.core.site.messages import SiteError

log = logging.getLogger(__name__)

DEFAULT_PORT = 1883
DEFAULT_TLS_PORT = 8883
RETRY_S = (0.2, 0.5, 1.0, 2.0)  # back-off between connection attempts
REFUSED_RETRY_S = 5.0  # a refused login or a certificate error is retried seldom


@dataclass(frozen=True)
class BrokerConfig:
    host: str = "127.0.0.1"
    port: int = DEFAULT_PORT
    tls: bool = False
    ca_file: str = ""  # the site's CA certificate (PEM); empty = the system's store
    username: str = ""
    password: str = ""
    keepalive_s: int = 15

    @classmethod
    def parse(
        cls, url: str, username: str = "", password: str = "", ca_file: str = ""
    ) -> BrokerConfig:
        """mqtt://HOST[:PORT] or mqtts://HOST[:PORT]; a SiteError names a bad address."""
        text = str(url).strip()
        if "://" not in text:
            text = "mqtt://" + text
        parts = urlsplit(text)
        if parts.scheme not in ("mqtt", "mqtts") or not parts.hostname:
            raise SiteError(
                f"The broker address {url!r} is not mqtt://HOST:PORT (or mqtts://HOST:PORT "
                "for TLS)."
            )
        try:
            port = parts.port
        except ValueError:
            raise SiteError(f"The broker address {url!r} has a bad port.") from None
        tls = parts.scheme == "mqtts"
        return cls(
            host=parts.hostname,
            port=port or (DEFAULT_TLS_PORT if tls else DEFAULT_PORT),
            tls=tls,
            ca_file=ca_file,
            username=username or (parts.username or ""),
            password=password or (parts.password or ""),
        )

    @property
    def url(self) -> str:
        return f"{'mqtts' if self.tls else 'mqtt'}://{self.host}:{self.port}"


def describe_refusal(reason: Any) -> str:
    text = str(reason)
    low = text.lower()
    if "authori" in low or "user name" in low or "password" in low or "bad user" in low:
        return f"the broker refused the login ({text}): check the user name and password"
    return f"the broker refused the connection ({text})"


class Link:
    """One client connection kept up by a thread; subclasses add what they send and receive."""

    def __init__(
        self,
        config: BrokerConfig,
        client_id: str,
        will: tuple[str, bytes] | None = None,
    ) -> None:
        import paho.mqtt.client as mqtt

        self.config = config
        self.client_id = client_id
        self.client = mqtt.Client(
            mqtt.CallbackAPIVersion.VERSION2,
            client_id=client_id,
            clean_session=False,
            protocol=mqtt.MQTTv311,
        )
        self.client.max_inflight_messages_set(100)
        self.client.max_queued_messages_set(0)
        if config.username:
            self.client.username_pw_set(config.username, config.password or None)
        if config.tls:
            self.client.tls_set(ca_certs=config.ca_file or None, cert_reqs=ssl.CERT_REQUIRED)
        if will is not None:
            self.client.will_set(will[0], will[1], qos=1, retain=True)
        self.client.on_connect = self._on_connect
        self.client.on_disconnect = self._on_disconnect
        self.connected = threading.Event()
        self.problem = ""  # the last trouble, in words ("" when the link is fine)
        self.fatal = False  # a refused login or a certificate error: retrying will not help
        self.state = "connecting"  # connecting | connected | offline | refused
        self.connects = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._on_change: Callable[[], None] | None = None

    # ---- the thread
    def start(self) -> None:
        self._thread = threading.Thread(target=self._main, name=f"mqtt-{self.client_id}")
        self._thread.daemon = True
        self._thread.start()

    def stop(self, disconnect: bool = True) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        if disconnect:
            try:
                self.client.disconnect()
                self.client.loop(timeout=0.1)
            except Exception:  # noqa: BLE001 - closing a link that may be half-open
                pass
        self.connected.clear()

    def _main(self) -> None:
        attempt = 0
        while not self._stop.is_set():
            if not self._connect_once():
                delay = REFUSED_RETRY_S if self.fatal else RETRY_S[min(attempt, len(RETRY_S) - 1)]
                attempt += 1
                self._stop.wait(delay)
                continue
            attempt = 0
            while not self._stop.is_set():
                rc = self.client.loop(timeout=0.05)
                if rc != 0:
                    break
                self.tick()
            self._set_offline()
        self.connected.clear()

    def _connect_once(self) -> bool:
        cfg = self.config
        try:
            self.client.connect(cfg.host, cfg.port, keepalive=cfg.keepalive_s)
        except ssl.SSLCertVerificationError as exc:
            return self._fail(f"TLS certificate error with {cfg.url}: {exc.verify_message}", True)
        except ssl.SSLError as exc:
            return self._fail(f"TLS error with {cfg.url}: {exc}", True)
        except OSError as exc:
            return self._fail(f"the broker {cfg.url} is unreachable ({exc.strerror or exc})")
        # wait for the CONNACK (the login's answer)
        deadline = time.monotonic() + 5.0
        while not self._stop.is_set() and time.monotonic() < deadline:
            if self.client.loop(timeout=0.05) != 0:
                break
            if self.connected.is_set() or self.state == "refused":
                break
        if not self.connected.is_set() and self.state != "refused":
            self._fail(f"the broker {cfg.url} did not answer")
        return self.connected.is_set()

    def _fail(self, problem: str, fatal: bool = False) -> bool:
        if problem != self.problem:
            log.warning("site link %s: %s", self.client_id, problem)
        self.problem = problem
        self.fatal = fatal
        self.state = "refused" if fatal else "offline"
        self._changed()
        return False

    def _set_offline(self) -> None:
        if self.connected.is_set():
            self.connected.clear()
            self.state = "offline"
            if not self._stop.is_set():  # not when this side closes the link
                self.problem = f"lost the link to {self.config.url}"
            self._changed()

    # ---- paho callbacks (in the link's thread)
    def _on_connect(self, client, userdata, flags, reason_code, properties=None) -> None:
        if reason_code.is_failure:
            self.fatal = True
            self.problem = describe_refusal(reason_code)
            self.state = "refused"
            log.warning("site link %s: %s", self.client_id, self.problem)
            self._changed()
            return
        self.connects += 1
        self.fatal = False
        self.problem = ""
        self.state = "connected"
        self.connected.set()
        self.on_connected()
        self._changed()

    def _on_disconnect(self, client, userdata, flags, reason_code, properties=None) -> None:
        self._set_offline()

    # ---- for subclasses
    def on_connected(self) -> None:
        """Called in the link's thread once the broker accepted the connection."""

    def tick(self) -> None:
        """Called in the link's thread about 20 times a second while connected."""

    def _changed(self) -> None:
        if self._on_change is not None:
            self._on_change()
