"""A roller's publisher: a job recorder that sends its passes, pose and status to the site.

`SitePublisher` has the recorder interface of a tracking run (`on_frame`, `on_event`,
`on_passmap`, `close`), so a `JobRun` feeds it like the archive. For each frame it

* moves the pose into the site frame (the georeference's projected system, in metres; the
  heading turned by the georeference's rotation) or keeps it local without a georeference;
* sweeps the drum line there with the pass map's own rule (`app.core.passmap.PassMap`) and
  turns the cells that step incremented into one pass message with the next sequence number,
  written to the spool (`app.core.site.spool`) before it is sent;
* sends the pose a few times a second (QoS 0, only while the link is up: a stale pose is of
  no use).

The link thread sends the spool's unsent messages in order, QoS 1, and marks each sent when the
broker acknowledged it. On every (re)connect it sends the job message (frame, georeference,
pass-map set-up) and the status, both retained; the last will marks the roller "offline".
`close()` queues the final status (with the last sequence number, so a site map knows it has
every pass) and waits up to `linger_s` for the spool to drain.
"""

from __future__ import annotations

import logging
import math
import threading
import time
import uuid
from pathlib import Path
from typing import Any

import numpy as np

from app.core.passmap import PassMap, PassMapConfig
from app.core.site import messages as msg
from app.core.site.link import BrokerConfig, Link
from app.core.site.spool import Spool

log = logging.getLogger(__name__)

POSE_HZ = 4.0
WINDOW = 50  # messages in flight (sent, not yet acknowledged)


class _SweepCapture(PassMap):
    """A pass map that hands out the cells each step incremented instead of keeping them."""

    def __init__(self, config: PassMapConfig) -> None:
        super().__init__(config)
        self.captured: list[tuple[np.ndarray, np.ndarray]] = []

    def _add(self, ix: np.ndarray, iy: np.ndarray) -> None:
        self.captured.append((ix.copy(), iy.copy()))

    def take(self) -> tuple[np.ndarray, np.ndarray]:
        parts, self.captured = self.captured, []
        if not parts:
            return np.empty(0, np.int64), np.empty(0, np.int64)
        return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def site_pose(
    georef: Any, x_m: float, y_m: float, heading_deg: float
) -> tuple[float, float, float]:
    """A local pose in the site frame (metres east, north; heading from north, CCW)."""
    if georef is None:
        return x_m, y_m, heading_deg
    e, n = georef.to_crs(x_m, y_m)
    unit = georef.unit_m
    return float(e) * unit, float(n) * unit, heading_deg + georef.rotation_deg


class SitePublisher(Link):
    def __init__(
        self,
        config: BrokerConfig,
        site: str,
        roller: str,
        passmap_config: PassMapConfig,
        spool_path: str | Path,
        georef: Any = None,
        session: str | None = None,
        job_name: str = "",
        pose_hz: float = POSE_HZ,
        linger_s: float = 10.0,
    ) -> None:
        self.site = msg.check_name(site, "site")
        self.roller = msg.check_name(roller, "roller")
        self.session = session or uuid.uuid4().hex[:16]
        self.topics = {k: msg.topic(self.site, self.roller, k) for k in msg.KINDS}
        will = msg.encode("status", self.roller, self.session, state="offline", t=0.0)
        super().__init__(
            config,
            f"rollerpath-{self.site}-{self.roller}",
            will=will_pair(self.topics["status"], will),
        )
        self.passmap_config = passmap_config
        self.georef = georef
        self.frame = "site" if georef is not None else "local"
        self.job_name = job_name
        # the local archive and job this publisher's job is also recorded in (set by the
        # command line; the georeference is then written there too), or None
        self.archive_job: tuple[str, str] | None = None
        self.pose_interval_s = 1.0 / pose_hz if pose_hz > 0 else math.inf
        self.linger_s = linger_s
        self.spool = Spool(spool_path)
        self.resumed_seq = self.spool.max_seq(self.session)  # a resumed session goes on
        self.seq = 0
        self.state = "connecting"
        self.run_state = "running"
        self._sweep = _SweepCapture(passmap_config)
        self._last_pose_at = -math.inf
        self._pose: tuple[float, float, float] | None = None
        self._inflight: dict[int, int] = {}  # paho mid -> spool row id
        self._acked: list[int] = []
        self._sent_up_to = 0  # spool id of the last message handed to the client
        self._ack_lock = threading.Lock()
        self.sent_count = 0
        self.left_in_spool = 0
        self.client.on_publish = self._on_publish
        self.client.on_message = self._on_message
        self.resent = 0
        self.start()

    # ---- the recorder interface (the job's thread)
    def on_frame(self, result: Any) -> None:
        x, y, h = float(result.x_m), float(result.y_m), float(result.heading_deg)
        if math.isfinite(x) and math.isfinite(y) and math.isfinite(h):
            x, y, h = site_pose(self.georef, x, y, h)
        self._sweep.update(x, y, h)
        ix, iy = self._sweep.take()
        now = time.time()
        if ix.size:
            self.seq += 1
            if self.seq > self.resumed_seq:
                payload = msg.encode(
                    "passes",
                    self.roller,
                    self.session,
                    seq=self.seq,
                    frame=self.frame,
                    c=self.passmap_config.cell_size_m,
                    t=now,
                    **msg.encode_cells(ix, iy),
                )
                self.spool.add(self.session, self.seq, self.topics["passes"], payload)
        if math.isfinite(x) and math.isfinite(y) and math.isfinite(h):
            self._pose = (x, y, h)
            mono = time.monotonic()
            if mono - self._last_pose_at >= self.pose_interval_s and self.connected.is_set():
                self._last_pose_at = mono
                self.client.publish(
                    self.topics["pose"],
                    msg.encode(
                        "pose",
                        self.roller,
                        self.session,
                        x=x,
                        y=y,
                        heading_deg=h,
                        t=now,
                        frame=self.frame,
                    ),
                    qos=0,
                )

    @property
    def resuming(self) -> bool:
        """True while a resumed session regenerates messages the spool already holds."""
        return self.seq < self.resumed_seq

    def on_event(self, kind: str, message: str = "") -> None:
        if kind in ("camera_lost", "stalled"):
            self._sweep.break_chain()

    def on_passmap(self, zone: int, grid: Any, stats: Any) -> None:
        pass

    def close(self, status: str = "complete") -> None:
        """Queue the final status, wait for the spool to drain (up to linger_s), stop."""
        self.run_state = "finished" if status == "complete" else status
        state = self.run_state if self.run_state in msg.STATES else "stopped"
        final_seq = max(self.seq, self.resumed_seq)
        self.spool.add(
            self.session,
            None,
            self.topics["status"],
            self._status_payload(state, final_seq),
            retain=True,
        )
        deadline = time.monotonic() + self.linger_s
        while time.monotonic() < deadline and self.spool.pending() and not self.fatal:
            time.sleep(0.05)
        left = self.spool.pending()
        self.stop(disconnect=True)
        self.spool.close()
        self.left_in_spool = left
        if left:
            log.warning(
                "%d site message(s) stay in the spool %s; they are sent by the next run that "
                "publishes with it",
                left,
                self.spool.path,
            )

    # ---- the link's thread
    def _status_payload(self, state: str, last_seq: int | None = None) -> bytes:
        fields: dict[str, Any] = {"state": state, "t": time.time(), "job": self.job_name}
        if last_seq is not None:
            fields["last_seq"] = int(last_seq)
        return msg.encode("status", self.roller, self.session, **fields)

    def job_payload(self) -> bytes:
        pm = self.passmap_config
        return msg.encode(
            "job",
            self.roller,
            self.session,
            job=self.job_name,
            frame=self.frame,
            georef=self.georef.to_dict() if self.georef is not None else None,
            cell_size_m=pm.cell_size_m,
            roller_width_m=pm.roller_width_m,
            required_passes=pm.required_passes,
            reference_offset_m=pm.reference_offset_m,
        )

    def on_connected(self) -> None:
        with self._ack_lock:
            self._inflight.clear()
            self._sent_up_to = 0  # resend whatever was not acknowledged
        self.client.subscribe(self.topics["resend"], qos=1)
        self.client.publish(self.topics["job"], self.job_payload(), qos=1, retain=True)
        if self.run_state == "running":
            self.client.publish(
                self.topics["status"], self._status_payload("running"), qos=1, retain=True
            )

    def tick(self) -> None:
        with self._ack_lock:
            acked, self._acked = self._acked, []
            room = WINDOW - len(self._inflight)
            after = self._sent_up_to
        if acked:
            self.spool.mark_sent(acked)
            self.sent_count += len(acked)
        if room <= 0:
            return
        for row in self.spool.unsent(after, room):
            info = self.client.publish(row.topic, row.payload, qos=row.qos, retain=row.retain)
            if info.rc != 0:
                break
            with self._ack_lock:
                self._inflight[info.mid] = row.id
                self._sent_up_to = row.id

    def _on_message(self, client, userdata, message) -> None:
        """A site map missed some passes (it joined late, or a broker lost them): resend."""
        try:
            m = msg.decode(message.topic, bytes(message.payload))
        except msg.MessageError as exc:
            log.warning("site publisher %s: resend request ignored: %s", self.roller, exc)
            return
        if m.kind != "resend":
            return
        n = self.spool.requeue(m.session, int(m.body["from_seq"]), int(m.body["to_seq"]))
        if n:
            self.resent += n
            with self._ack_lock:
                self._sent_up_to = 0  # the requeued rows lie behind the send pointer

    def _on_publish(self, client, userdata, mid, reason_code=None, properties=None) -> None:
        with self._ack_lock:
            row = self._inflight.pop(mid, None)
            if row is not None:
                self._acked.append(row)

    def link_summary(self) -> dict:
        return {
            "broker": self.config.url,
            "site": self.site,
            "roller": self.roller,
            "session": self.session,
            "frame": self.frame,
            "pass_messages": max(self.seq, self.resumed_seq),
            "state": self.state,
            "problem": self.problem,
            "spool": str(self.spool.path),
        }


def will_pair(topic_name: str, payload: bytes) -> tuple[str, bytes]:
    return topic_name, payload
