"""The command line's one progress display (tqdm), for every long command.

`CliProgress` writes to stderr only, so `--json` output on stdout stays clean:

- on a terminal, one bar updated in place: fraction done, count, rate, time gone and time
  left (tqdm);
- on a file or pipe (`> log.txt 2>&1`), never a carriage return: a plain line at most every
  `log_every_s` seconds (default 30) and one at the end, e.g.
  ``track: 1200/5000 frames (24.0 %), 310.2 frames/s, 00:12 left, 120.50 m``.

Use it as a context manager::

    with CliProgress("track", total=n, unit="frames") as bar:
        for ...:
            bar.update_to(done, postfix=f"{d:.2f} m")
            bar.message("warning: ...")      # a whole line, above the bar

`bar.callback` has the core's progress shape, ``callback(fraction, message)`` (see
`app.core.progress.Progress`), for rendering and other work measured as a fraction.
"""

from __future__ import annotations

import sys
import time
from typing import IO, Any

from tqdm import tqdm

# tqdm's statistics in the same format on a terminal and in a log line
_BAR = "{desc}: {percentage:5.1f}%|{bar}| {n_fmt}/{total_fmt}{unit} [{elapsed}<{remaining}, {rate_fmt}{postfix}]"
_BAR_NO_TOTAL = "{desc}: {n_fmt}{unit} [{elapsed}, {rate_fmt}{postfix}]"
_LINE = (
    "{desc}: {n_fmt}/{total_fmt}{unit} ({percentage:.1f} %), {rate_fmt}, {remaining} left{postfix}"
)
_LINE_NO_TOTAL = "{desc}: {n_fmt}{unit}, {rate_fmt}, {elapsed} gone{postfix}"


def is_terminal(stream: Any) -> bool:
    """True when `stream` is an interactive terminal (a closed or odd stream is not)."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False


class CliProgress:
    """A progress display on stderr: a tqdm bar on a terminal, occasional plain lines elsewhere.

    `total` may be None (a camera, a source of unknown length): then the count, the rate and
    the time gone are shown. `fraction_total` is the count that `callback`'s fractions are
    scaled to (1000 steps by default when there is no `total`).
    """

    def __init__(
        self,
        desc: str,
        total: float | None = None,
        unit: str = "frames",
        stream: IO[str] | None = None,
        log_every_s: float = 30.0,
        disable: bool = False,
    ) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.desc = desc
        self.unit = unit
        self.total = total if total else None
        self.terminal = is_terminal(self.stream)
        self.disable = disable
        self.log_every_s = float(log_every_s)
        self.n: float = 0
        self.postfix = ""
        self._started = time.monotonic()
        self._last_line = self._started
        self._last_line_n: float | None = None
        self._closed = False
        self._bar: tqdm | None = None
        if self.terminal and not disable:
            self._bar = self._new_bar()

    # -------------------------------------------------------------- tqdm on a terminal
    def _new_bar(self) -> tqdm:
        return tqdm(
            total=self.total,
            desc=self.desc,
            unit=f" {self.unit}" if self.unit else "",
            file=self.stream,
            dynamic_ncols=True,
            mininterval=0.2,
            leave=True,
            bar_format=_BAR if self.total else _BAR_NO_TOTAL,
        )

    # -------------------------------------------------------------- updates
    def set_total(self, total: float | None) -> None:
        """Change the total (when a source learns its length late)."""
        self.total = total if total else None
        if self._bar is not None:
            self._bar.total = self.total
            self._bar.bar_format = _BAR if self.total else _BAR_NO_TOTAL
            self._bar.refresh()

    def update_to(self, n: float, postfix: str | None = None, total: float | None = None) -> None:
        """Show `n` done so far (an absolute count), with an optional short postfix."""
        if total is not None and (total or None) != self.total:
            self.set_total(total)
        if postfix is not None:
            self.postfix = postfix
        self.n = n
        if self.disable or self._closed:
            return
        if self._bar is not None:
            if postfix is not None:
                self._bar.set_postfix_str(postfix, refresh=False)
            self._bar.update(n - self._bar.n)
            return
        now = time.monotonic()
        if now - self._last_line >= self.log_every_s:
            self._write_line(now)

    def callback(self, fraction: float | None, message: str = "") -> None:
        """The core's progress shape: `fraction` of the work done (None: a message only)."""
        if fraction is None:
            if message:
                self.message(message)
            return
        scale = self.total if self.total else 1000
        if self.total is None:
            self.set_total(scale)
        self.update_to(round(max(0.0, min(1.0, float(fraction))) * scale), postfix=message or None)

    def message(self, text: str) -> None:
        """A whole line (a warning, a note) that does not disturb the bar."""
        if self.disable:
            return
        if self._bar is not None and not self._closed:
            self._bar.write(text, file=self.stream)
        else:
            self.stream.write(text + "\n")
            self.stream.flush()

    # -------------------------------------------------------------- plain lines for logs
    def line(self) -> str:
        """The current state as one plain line (no carriage return, no bar)."""
        elapsed = time.monotonic() - self._started
        rate = self.n / elapsed if elapsed > 0 else None
        fmt = _LINE if self.total else _LINE_NO_TOTAL
        text = tqdm.format_meter(
            n=self.n,
            total=self.total,
            elapsed=elapsed,
            prefix=self.desc,
            unit=f" {self.unit}" if self.unit else "",
            rate=rate,
            bar_format=fmt,
            postfix=self.postfix or None,
        )
        return str(text).replace("\r", "")

    def _write_line(self, now: float) -> None:
        self._last_line = now
        self._last_line_n = self.n
        self.stream.write(self.line() + "\n")
        self.stream.flush()

    # -------------------------------------------------------------- end
    def close(self) -> None:
        """Finish: the bar's last state stays on screen; a log gets one last line."""
        if self._closed:
            return
        self._closed = True
        if self.disable:
            return
        if self._bar is not None:
            self._bar.close()
        elif self._last_line_n != self.n:
            self._write_line(time.monotonic())

    def __enter__(self) -> CliProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
