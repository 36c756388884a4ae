"""The site map's subscriber: one persistent-session client feeding a `SiteMap`."""

from __future__ import annotations

import time
import uuid

from app.core.site import messages as msg
from app.core.site.link import BrokerConfig, Link
from app.core.site.sitemap import SiteMap


class SiteSubscriber(Link):
    """Subscribes to every roller of `sitemap.site` (QoS 1) on each (re)connect.

    The client id is fixed for a given `name`, so with a broker that keeps sessions the
    messages published while this side was away are delivered when it comes back.
    """

    def __init__(self, config: BrokerConfig, sitemap: SiteMap, name: str | None = None) -> None:
        self.sitemap = sitemap
        self.filter = msg.site_filter(sitemap.site)
        super().__init__(
            config, f"rollerpath-sitemap-{sitemap.site}-{name or uuid.uuid4().hex[:8]}"
        )
        self.client.on_message = self._on_message
        self._gaps_checked = 0.0
        self.resend_requests = 0
        self.start()

    def on_connected(self) -> None:
        self.client.subscribe(self.filter, qos=1)

    def tick(self) -> None:
        now = time.time()
        if now - self._gaps_checked < 0.5:
            return
        self._gaps_checked = now
        for roller, session, lo, hi in self.sitemap.gaps(now):
            payload = msg.encode("resend", roller, session, from_seq=lo, to_seq=hi)
            self.client.publish(msg.topic(self.sitemap.site, roller, "resend"), payload, qos=1)
            self.resend_requests += 1

    def _on_message(self, client, userdata, message) -> None:
        self.sitemap.handle(message.topic, bytes(message.payload))
