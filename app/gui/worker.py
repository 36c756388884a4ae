"""One worker pattern, written once: run a core generator in a QThread.

`GeneratorWorker(fn, *args)` calls `fn(*args, **kwargs)`, which returns an iterator; every
yielded value is emitted with `yielded` (queued to the GUI thread), then `finished` once. An
exception is emitted with `errored` (the GUI decides how to show it). `quit()` asks the loop to
stop between yields; `pause()` / `resume()` hold it between yields. Messages should be frozen
dataclasses of numpy arrays; the worker never touches a widget.

For a plain long function (no generator), `FunctionWorker` emits `returned` with its result.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Iterator
from typing import Any

from PySide6.QtCore import QThread, Signal

log = logging.getLogger(__name__)


class GeneratorWorker(QThread):
    yielded = Signal(object)
    errored = Signal(object)
    returned = Signal(object)
    done = Signal()

    def __init__(self, fn: Callable[..., Iterator[Any]], *args: Any, **kwargs: Any) -> None:
        super().__init__()
        self._fn = fn
        self._args = args
        self._kwargs = kwargs
        self._quit = threading.Event()
        self._running = threading.Event()
        self._running.set()

    # called from the GUI thread
    def quit(self) -> None:  # type: ignore[override]
        self._quit.set()
        self._running.set()

    def pause(self) -> None:
        self._running.clear()

    def resume(self) -> None:
        self._running.set()

    @property
    def paused(self) -> bool:
        return not self._running.is_set()

    @property
    def abort_requested(self) -> bool:
        return self._quit.is_set()

    def should_stop(self) -> bool:
        """For core functions that take a stop check."""
        return self._quit.is_set()

    def stop_and_wait(self, timeout_ms: int = 5000) -> bool:
        self.quit()
        return self.wait(timeout_ms)

    def run(self) -> None:  # worker thread
        try:
            gen = self._fn(*self._args, **self._kwargs)
            result = None
            if hasattr(gen, "__next__"):
                try:
                    while not self._quit.is_set():
                        self._running.wait()
                        if self._quit.is_set():
                            break
                        try:
                            value = next(gen)
                        except StopIteration as stop:
                            result = stop.value
                            break
                        self.yielded.emit(value)
                finally:
                    close = getattr(gen, "close", None)
                    if close:
                        close()
            else:
                result = gen
            self.returned.emit(result)
        except Exception as exc:  # reported to the GUI thread, shown there
            log.exception("worker %s failed", getattr(self._fn, "__name__", self._fn))
            self.errored.emit(exc)
        finally:
            self.done.emit()


class FunctionWorker(GeneratorWorker):
    """Run a plain function in a thread; its return value arrives with `returned`."""
