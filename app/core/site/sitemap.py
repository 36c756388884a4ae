"""The site map: every roller's passes combined in the site frame, counted once each.

`SiteMap.handle(topic, payload)` takes the messages of one site as they come (any order, any
number of times). A pass message adds its cells once per (roller, session, seq); a repeat is
counted as a duplicate and ignored. Rollers with a georeference share one grid in the site frame
(the projected system in metres; the first such roller's cell size, a roller with another cell
size is kept apart); a cell rolled twice by A and once by B reads 3. A roller without a
georeference is kept apart, in its own local grid, and never enters the combined count.

A bad message (not JSON, an unknown format version, fields of the wrong kind) is refused with a
note on that roller (or on the site, when the topic names none), and the rest goes on.

`complete` is True once every roller seen has finished and every pass message up to its last
sequence number has arrived (the `site-map` command then ends).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from app.core.passmap import PassGrid
from app.core.site import messages as msg

log = logging.getLogger(__name__)

# roller colours (RGB), in the order rollers appear; distinct from the pass-count ramp
COLOURS = (
    (31, 119, 180),
    (214, 39, 40),
    (148, 103, 189),
    (23, 190, 207),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (255, 127, 14),
    (44, 160, 44),
)
MAX_NOTES = 20
GAP_WAIT_S = 2.0  # a gap in a roller's sequence numbers this old is asked for again


class _SeqSet:
    """The sequence numbers received: a contiguous run 1..low plus the ones beyond it."""

    def __init__(self) -> None:
        self.low = 0
        self.above: set[int] = set()
        self.gap_since = 0.0  # when a gap was first seen (0: none)
        self.asked_at = 0.0  # when its passes were last asked for again

    def add(self, seq: int) -> bool:
        if seq <= self.low or seq in self.above:
            return False
        self.above.add(seq)
        while self.low + 1 in self.above:
            self.low += 1
            self.above.discard(self.low)
        return True

    @property
    def highest(self) -> int:
        return max(self.above) if self.above else self.low

    def missing(self, up_to: int) -> int:
        return max(0, up_to - self.low - len([s for s in self.above if s <= up_to]))


@dataclass
class RollerView:
    """What the site map knows of one roller."""

    name: str
    colour: tuple[int, int, int]
    frame: str = "?"  # "site" (georeferenced), "local", or "?" before its first message
    job: dict = field(default_factory=dict)
    state: str = "unknown"  # running | finished | offline | stopped | failed | unknown
    last_seen: float = 0.0  # time.time() of the last message
    pose: tuple[float, float, float] | None = None  # in its frame (site or local)
    roller_width_m: float = 0.0
    cell_size_m: float = 0.0
    sessions: dict[str, _SeqSet] = field(default_factory=dict)
    final_seq: dict[str, int] = field(default_factory=dict)  # session -> last_seq when finished
    latest_session: str = ""
    messages: int = 0
    duplicates: int = 0
    cells_added: int = 0
    local_counts: Counter = field(default_factory=Counter)  # only without a georeference
    apart: str = ""  # why it is not in the combined count ("" = it is)
    notes: list[str] = field(default_factory=list)

    def age_s(self, now: float | None = None) -> float | None:
        if not self.last_seen:
            return None
        return max(0.0, (now or time.time()) - self.last_seen)

    @property
    def done(self) -> bool:
        if self.state != "finished" or not self.latest_session:
            return False
        for session, seqs in self.sessions.items():
            last = self.final_seq.get(session)
            if last is None:
                if session == self.latest_session:
                    return False
                if seqs.above:  # an earlier (killed) session: everything sent must be here
                    return False
            elif seqs.missing(last) or seqs.highest > last:
                return False
        return self.latest_session in self.final_seq

    def note(self, text: str) -> None:
        if not self.notes or self.notes[-1] != text:
            self.notes.append(text)
            del self.notes[:-MAX_NOTES]


class SiteMap:
    """Thread-safe: the subscriber's thread feeds it, a form or the command reads it."""

    def __init__(self, site: str, cell_size_m: float | None = None, required_passes: int = 0):
        self.site = msg.check_name(site, "site")
        self.cell_size_m = cell_size_m  # fixed by the first georeferenced roller otherwise
        self.required_passes = required_passes
        self.crs = ""
        self.counts: Counter = Counter()
        self.rollers: dict[str, RollerView] = {}
        self.notes: list[str] = []  # problems not tied to one roller
        self.rejected = 0
        self.delays_s: list[float] = []  # pass message creation -> counted here
        self.expected: set[str] = set()
        self.version = 0  # bumped on every change (a form redraws when it moved)
        self._lock = threading.RLock()

    def expect(self, name: str) -> None:
        """Count `complete` only once this roller has finished too."""
        self.expected.add(name)

    # ---- feeding
    def roller(self, name: str) -> RollerView:
        view = self.rollers.get(name)
        if view is None:
            view = RollerView(name, COLOURS[len(self.rollers) % len(COLOURS)])
            self.rollers[name] = view
        return view

    def handle(self, topic_name: str, payload: bytes, now: float | None = None) -> str:
        """Take one message; returns "ok", "duplicate" or "rejected: why"."""
        now = time.time() if now is None else now
        with self._lock:
            try:
                m = msg.decode(topic_name, payload)
            except msg.MessageError as exc:
                self.rejected += 1
                where = self._roller_of(topic_name)
                text = f"message on {topic_name} ignored: {exc}"
                if where is not None:
                    self.roller(where).note(text)
                else:
                    self.notes.append(text)
                    del self.notes[:-MAX_NOTES]
                log.warning("site map: %s", text)
                return f"rejected: {exc}"
            view = self.roller(m.roller)
            view.last_seen = now
            view.messages += 1
            self.version += 1
            return getattr(self, f"_on_{m.kind}")(view, m, now)

    def _roller_of(self, topic_name: str) -> str | None:
        parts = topic_name.split("/")
        if len(parts) == 4 and parts[0] == msg.ROOT and parts[1] == self.site and parts[2]:
            return parts[2]
        return None

    def _on_job(self, view: RollerView, m: msg.Message, now: float) -> str:
        b = m.body
        view.job = b
        view.roller_width_m = float(b["roller_width_m"])
        view.cell_size_m = float(b["cell_size_m"])
        if not self.required_passes:
            self.required_passes = int(b["required_passes"])
        geo = b.get("georef")
        view.frame = "site" if geo is not None else "local"
        if geo is not None:
            crs = str(geo.get("crs", ""))
            if not self.crs:
                self.crs = crs
            if crs != self.crs:
                view.apart = (
                    f"its georeference is in {crs}, the site's in {self.crs}: not in the count"
                )
        self._check_frame(view, view.frame, view.cell_size_m)
        return "ok"

    def _check_frame(self, view: RollerView, frame: str, cell: float) -> None:
        if frame == "local":
            view.frame = "local"
            view.apart = "no georeference: shown apart, not in the combined count"
            return
        if view.frame == "?":
            view.frame = "site"
        if self.cell_size_m is None:
            self.cell_size_m = cell
        if abs(cell - self.cell_size_m) > 1e-9 and not view.apart:
            view.apart = (
                f"its cells are {cell:g} m, the site map's {self.cell_size_m:g} m: not in the count"
            )

    def _on_passes(self, view: RollerView, m: msg.Message, now: float) -> str:
        b = m.body
        seqs = view.sessions.setdefault(m.session, _SeqSet())
        if not view.latest_session:
            view.latest_session = m.session
        if not seqs.add(int(b["seq"])):
            view.duplicates += 1
            return "duplicate"
        self._check_frame(view, str(b["frame"]), float(b["c"]))
        ix, iy = msg.cells_of(b)
        if b["frame"] == "local" or view.apart:
            view.local_counts.update(zip(ix, iy))
        else:
            self.counts.update(zip(ix, iy))
        view.cells_added += len(ix)
        self.delays_s.append(now - float(b["t"]))
        return "ok"

    def _on_resend(self, view: RollerView, m: msg.Message, now: float) -> str:
        return "ok"  # another site map's request to that roller

    def gaps(self, now: float | None = None, wait_s: float = GAP_WAIT_S) -> list[tuple]:
        """(roller, session, from_seq, to_seq) of the passes missing for more than wait_s
        (a late start, or a broker that lost them): to ask the roller for them again."""
        now = time.time() if now is None else now
        out = []
        with self._lock:
            for v in self.rollers.values():
                for session, seqs in v.sessions.items():
                    top = max(seqs.highest, v.final_seq.get(session, 0))
                    if top <= seqs.low:
                        seqs.gap_since = 0.0
                        continue
                    if not seqs.gap_since:
                        seqs.gap_since = now
                    if now - seqs.gap_since >= wait_s and now - seqs.asked_at >= wait_s:
                        seqs.asked_at = now
                        hi = min(a for a in seqs.above) - 1 if seqs.above else top
                        out.append((v.name, session, seqs.low + 1, hi))
        return out

    def _on_pose(self, view: RollerView, m: msg.Message, now: float) -> str:
        b = m.body
        view.pose = (float(b["x"]), float(b["y"]), float(b["heading_deg"]))
        return "ok"

    def _on_status(self, view: RollerView, m: msg.Message, now: float) -> str:
        b = m.body
        view.state = str(b["state"])
        if view.state == "running" and m.session != view.latest_session:
            view.latest_session = m.session
        view.sessions.setdefault(m.session, _SeqSet())
        if view.state == "finished":
            view.latest_session = m.session
            view.final_seq[m.session] = int(b.get("last_seq", 0))
        return "ok"

    # ---- reading
    @property
    def complete(self) -> bool:
        with self._lock:
            if not self.rollers or not self.expected <= set(self.rollers):
                return False
            return all(v.done for v in self.rollers.values() if v.messages)

    def grid(self) -> PassGrid:
        """The combined count (site frame, metres); shape (0, 0) before any pass."""
        with self._lock:
            return counter_grid(self.counts, self.cell_size_m or 0.1)

    def local_grid(self, name: str) -> PassGrid:
        with self._lock:
            view = self.rollers[name]
            return counter_grid(view.local_counts, view.cell_size_m or 0.1)

    def snapshot(self, now: float | None = None) -> list[dict[str, Any]]:
        """One dict per roller for a table: name, colour, frame, link state, age, notes."""
        now = time.time() if now is None else now
        with self._lock:
            out = []
            for v in self.rollers.values():
                age = v.age_s(now)
                out.append(
                    {
                        "roller": v.name,
                        "colour": v.colour,
                        "frame": v.frame,
                        "state": v.state,
                        "age_s": None if age is None else round(age, 2),
                        "pose": v.pose,
                        "roller_width_m": v.roller_width_m,
                        "in_count": v.frame == "site" and not v.apart,
                        "apart": v.apart,
                        "pass_messages": sum(s.low + len(s.above) for s in v.sessions.values()),
                        "duplicates": v.duplicates,
                        "cells": v.cells_added,
                        "job": v.job.get("job", ""),
                        "notes": list(v.notes),
                    }
                )
            return out


def counter_grid(counts: Counter, cell: float) -> PassGrid:
    if not counts:
        return PassGrid(np.zeros((0, 0), dtype=np.int32), 0.0, 0.0, cell)
    keys = np.array(list(counts.keys()), dtype=np.int64)
    vals = np.array(list(counts.values()), dtype=np.int32)
    i0, j0 = int(keys[:, 0].min()), int(keys[:, 1].min())
    i1, j1 = int(keys[:, 0].max()), int(keys[:, 1].max())
    grid = np.zeros((j1 - j0 + 1, i1 - i0 + 1), dtype=np.int32)
    grid[keys[:, 1] - j0, keys[:, 0] - i0] = vals
    return PassGrid(grid, round(i0 * cell, 9), round(j0 * cell, 9), cell)


def round_origin(grid: PassGrid, metres: float = 100.0) -> tuple[int, int]:
    """Cell indices of a round origin at or below the grid (a whole number of `metres`), so
    that a map of the site frame can be shown and stored with small numbers."""
    if not grid.counts.size:
        return 0, 0
    step = max(1, int(round(metres / grid.cell_size_m)))
    ix0, iy0 = grid.index_origin()
    return (ix0 // step) * step, (iy0 // step) * step


def shifted(grid: PassGrid, origin: tuple[int, int]) -> PassGrid:
    """The grid in the frame whose (0, 0) is the cell `origin` of the site frame."""
    cell = grid.cell_size_m
    ix0, iy0 = grid.index_origin()
    return PassGrid(
        grid.counts, round((ix0 - origin[0]) * cell, 9), round((iy0 - origin[1]) * cell, 9), cell
    )
