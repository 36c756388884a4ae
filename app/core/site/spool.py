"""The publisher's disk spool: every message that must reach the site, until the broker has it.

An SQLite file of its own (one table, `site_spool`, made with IF NOT EXISTS). A message is
written here before it is sent, and marked sent only when the broker acknowledged it (QoS 1
PUBACK); so a lost link, a broker restart or a killed process loses nothing: the next link (or
the next run with the same spool) sends what is left, oldest first. A pass message has a
(session, seq) key: adding it again (a resumed replay regenerating its messages) changes
nothing, and receivers count each key once, so a message sent twice is never counted twice.
"""

from __future__ import annotations

import sqlite3
import threading
from dataclasses import dataclass
from pathlib import Path

from app.core.site.messages import SiteError

SCHEMA = """
CREATE TABLE IF NOT EXISTS site_spool (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    session TEXT NOT NULL,
    seq INTEGER,
    topic TEXT NOT NULL,
    payload BLOB NOT NULL,
    qos INTEGER NOT NULL DEFAULT 1,
    retain INTEGER NOT NULL DEFAULT 0,
    sent INTEGER NOT NULL DEFAULT 0,
    UNIQUE (session, seq)
);
CREATE INDEX IF NOT EXISTS site_spool_unsent ON site_spool (sent, id);
"""


@dataclass(frozen=True)
class SpoolRow:
    id: int
    topic: str
    payload: bytes
    qos: int
    retain: bool


class Spool:
    """Thread-safe (one connection under a lock)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(str(self.path), check_same_thread=False, timeout=10)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.executescript(SCHEMA)
        except (OSError, sqlite3.Error) as exc:
            raise SiteError(f"The site spool {self.path} cannot be opened: {exc}") from exc
        self._lock = threading.Lock()

    def add(
        self,
        session: str,
        seq: int | None,
        topic: str,
        payload: bytes,
        qos: int = 1,
        retain: bool = False,
    ) -> bool:
        """Store one message; False when (session, seq) was stored already."""
        with self._lock:
            cur = self._db.execute(
                "INSERT OR IGNORE INTO site_spool (session, seq, topic, payload, qos, retain) "
                "VALUES (?, ?, ?, ?, ?, ?)",
                (session, seq, topic, payload, qos, int(retain)),
            )
            self._db.commit()
            return cur.rowcount == 1

    def unsent(self, after_id: int = 0, limit: int = 100) -> list[SpoolRow]:
        with self._lock:
            rows = self._db.execute(
                "SELECT id, topic, payload, qos, retain FROM site_spool "
                "WHERE sent = 0 AND id > ? ORDER BY id LIMIT ?",
                (after_id, limit),
            ).fetchall()
        return [SpoolRow(int(r[0]), r[1], bytes(r[2]), int(r[3]), bool(r[4])) for r in rows]

    def mark_sent(self, ids: list[int]) -> None:
        if not ids:
            return
        with self._lock:
            self._db.executemany("UPDATE site_spool SET sent = 1 WHERE id = ?", [(i,) for i in ids])
            self._db.commit()

    def requeue(self, session: str, from_seq: int, to_seq: int) -> int:
        """Mark pass messages of a session unsent again (a site map asked for them)."""
        with self._lock:
            cur = self._db.execute(
                "UPDATE site_spool SET sent = 0 WHERE session = ? AND seq BETWEEN ? AND ?",
                (session, int(from_seq), int(to_seq)),
            )
            self._db.commit()
            return int(cur.rowcount)

    def pending(self) -> int:
        with self._lock:
            return int(
                self._db.execute("SELECT COUNT(*) FROM site_spool WHERE sent = 0").fetchone()[0]
            )

    def max_seq(self, session: str) -> int:
        with self._lock:
            row = self._db.execute(
                "SELECT MAX(seq) FROM site_spool WHERE session = ?", (session,)
            ).fetchone()
        return int(row[0] or 0)

    def close(self) -> None:
        with self._lock:
            try:
                self._db.close()
            except sqlite3.Error:
                pass
