"""The command line: `python -m app COMMAND ...`.

Each subcommand is one module in `app/commands/` that defines
    NAME: str, HELP: str, add_arguments(parser) -> None, run(args) -> int
and is found automatically, so a new capability adds a file and touches nothing else.
A `RollerPathError` is printed as `error: <message>` (exit 2), never as a traceback; anything
unexpected is logged in full and summarised in one line (exit 1).

While a command runs, SIGTERM and SIGHUP (and on Windows Ctrl-Break, closing the console
window, logging off and shutting down) stop it the way Ctrl-C does: a KeyboardInterrupt in the
main thread, so every command's own clean-up (outputs finished and labelled "stopped", the
archive job closed) runs for them too.
"""

from __future__ import annotations

import _thread
import argparse
import contextlib
import importlib
import importlib.util
import logging
import pkgutil
import re
import signal
import sys
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path

from app import __version__, commands
from app.core.errors import RollerPathError
from app.core.fileio import USER_ERRNOS, describe_os_error
from app.core.logs import setup_logging, user_message
from app.core.settings import ARCHIVE_SUFFIX

log = logging.getLogger(__name__)


# Windows console control events (wincon.h) that end the process after the handler returns
_CONSOLE_EVENTS = {2: "console window closed", 5: "logoff", 6: "shutdown"}
#: how long a console close / logoff may hold the process for the clean-up (Windows allows 5 s
#: for a close and ends the process when the handler returns)
CONSOLE_GRACE_S = 4.5


class StopSignals:
    """Turns termination requests into a KeyboardInterrupt in the main thread, once.

    A second request while the command is cleaning up is ignored, so the clean-up completes.
    """

    def __init__(self) -> None:
        self.received: str | None = None
        self.active = True  # False once the command has returned
        self.signal_number: int | None = None
        self.finished = threading.Event()
        self._previous: dict[int, object] = {}
        self._console_callback: object = None

    def _on_signal(self, signum: int, _frame: object) -> None:
        if not self.active:
            return  # the command has ended: nothing left to stop
        if self.received is not None:
            log.warning("%s again while stopping: ignored", signal.Signals(signum).name)
            return
        self.received = signal.Signals(signum).name
        self.signal_number = signum
        log.warning("%s received: stopping as for Ctrl-C", self.received)
        raise KeyboardInterrupt

    def _on_console_event(self, event: int) -> bool:
        if event not in _CONSOLE_EVENTS:
            return False  # Ctrl-C, Ctrl-Break: Python's signal handlers deal with them
        if self.received is None and self.active:
            self.received = _CONSOLE_EVENTS[event]
            log.warning("%s: stopping as for Ctrl-C", self.received)
            _thread.interrupt_main()
        # the process ends as soon as this returns: give the main thread time to clean up
        self.finished.wait(CONSOLE_GRACE_S)
        return True

    def install(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        for name in ("SIGTERM", "SIGHUP", "SIGBREAK"):
            sig = getattr(signal, name, None)
            if sig is None:
                continue
            try:
                self._previous[sig] = signal.signal(sig, self._on_signal)
            except (OSError, ValueError):  # not settable here
                pass
        if sys.platform == "win32":
            self._install_console_handler()

    def _install_console_handler(self) -> None:
        try:
            import ctypes
            from ctypes import wintypes

            prototype = ctypes.WINFUNCTYPE(wintypes.BOOL, wintypes.DWORD)  # type: ignore[attr-defined]
            callback = prototype(lambda event: bool(self._on_console_event(int(event))))
            if ctypes.windll.kernel32.SetConsoleCtrlHandler(callback, True):  # type: ignore[attr-defined]
                self._console_callback = callback  # keep it alive while installed
        except (AttributeError, OSError):
            log.warning("console close handler not installed", exc_info=True)

    def uninstall(self) -> None:
        self.active = False
        self.finished.set()
        for sig, previous in self._previous.items():
            with contextlib.suppress(OSError, ValueError, TypeError):
                signal.signal(sig, previous)  # type: ignore[arg-type]
        self._previous.clear()
        if self._console_callback is not None:
            with contextlib.suppress(AttributeError, OSError):
                import ctypes

                ctypes.windll.kernel32.SetConsoleCtrlHandler(self._console_callback, False)  # type: ignore[attr-defined]
            self._console_callback = None

    def exit_code(self, code: int) -> int:
        """The shell's convention for a process ended by a signal (128 + its number)."""
        if self.signal_number is not None and code in (130, 0):
            return 128 + self.signal_number
        return code


@contextlib.contextmanager
def stop_signals() -> Iterator[StopSignals]:
    stops = StopSignals()
    stops.install()
    try:
        yield stops
    finally:
        stops.uninstall()


class _Unavailable:
    """Stands in for a command whose module (or its options) failed to load, so that one
    broken command (a missing optional library, say) does not take the others down with it."""

    def __init__(self, name: str, exc: BaseException) -> None:
        self.NAME = name
        self.HELP = f"(unavailable: {type(exc).__name__})"
        self.error = exc

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        pass  # main() lets any arguments through to run(), which explains the problem

    def run(self, _args: argparse.Namespace) -> int:
        log.error("command %s unavailable", self.NAME, exc_info=self.error)
        raise RollerPathError(
            f"The {self.NAME} command cannot be loaded ({type(self.error).__name__}: "
            f"{self.error}); this installation is incomplete. The other commands work."
        )


def _declared_name(module_name: str) -> str | None:
    """The NAME a command module declares, read from its source (it failed to import)."""
    try:
        spec = importlib.util.find_spec(f"{commands.__name__}.{module_name}")
        text = Path(spec.origin).read_text(encoding="utf-8") if spec and spec.origin else ""
    except (ImportError, OSError, ValueError):
        return None
    match = re.search(r"^NAME\s*=\s*[\"']([\w-]+)[\"']", text, re.MULTILINE)
    return match.group(1) if match else None


def discover_commands() -> dict[str, object]:
    found: dict[str, object] = {}
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda i: i.name):
        if info.name.startswith("_") or info.name == "options":
            continue
        try:
            module = importlib.import_module(f"{commands.__name__}.{info.name}")
        except Exception as exc:  # a broken command must not break the others (logged on use)
            name = _declared_name(info.name)
            if name:  # a helper module (no NAME) that fails is simply not a command
                found[name] = _Unavailable(name, exc)
            continue
        name = getattr(module, "NAME", None)
        if name and callable(getattr(module, "run", None)):
            found[name] = module
    return found


def build_parser(found: dict[str, object] | None = None) -> argparse.ArgumentParser:
    found = discover_commands() if found is None else found
    parser = argparse.ArgumentParser(
        prog="rollerpath",
        description="RollerPath: pass-count mapping for compaction rollers from one camera. "
        "Without a command it opens the application.",
    )
    parser.add_argument("--version", action="version", version=f"RollerPath {__version__}")
    parser.add_argument(
        "--self-test",
        action="store_true",
        help="check headless that this installation works (calibration, rendering, tracking, "
        "video, archive, drawing), exit non-zero on failure",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module in list(found.items()):
        p = sub.add_parser(
            name,
            help=module.HELP,  # type: ignore[attr-defined]
            description=getattr(module, "DESCRIPTION", module.HELP),  # type: ignore[attr-defined]
        )
        try:
            module.add_arguments(p)  # type: ignore[attr-defined]
        except Exception as exc:
            broken = _Unavailable(name, exc)
            found[name] = broken
            broken.add_arguments(p)  # take whatever follows; running it explains the problem
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    # a log file that cannot be written (disk full, file size limit) must not print a
    # "--- Logging error ---" traceback for every line: the log is lost, the command goes on
    logging.raiseExceptions = False
    if len(argv) == 1 and argv[0].lower().endswith(ARCHIVE_SUFFIX) and Path(argv[0]).is_file():
        # a job archive double-clicked in the file manager: open it in the archive viewer
        from app.gui.application import run_gui

        return run_gui(archive=Path(argv[0]))
    found = discover_commands()
    parser = build_parser(found)
    args, unknown = parser.parse_known_args(argv)
    if unknown and not isinstance(found.get(args.command or ""), _Unavailable):
        parser.parse_args(argv)  # argparse's own message for the unknown arguments (exit 2)
    if args.self_test:
        from app.selftest import run_self_test

        setup_logging()
        return run_self_test()
    if not args.command:
        from app.gui.application import run_gui

        return run_gui()
    logs = setup_logging()
    if logs.warning:
        print(f"warning: {logs.warning}", file=sys.stderr)
    with stop_signals() as stops:
        try:
            code = _run_command(found[args.command], args)
        except KeyboardInterrupt:  # a stop request in the last instant of the command
            code = 130
        finally:
            stops.active = False
        if stops.received:
            print(f"stopped: {stops.received}", file=sys.stderr)
        return stops.exit_code(code)


def _run_command(module: object, args: argparse.Namespace) -> int:
    try:
        return int(module.run(args) or 0)  # type: ignore[attr-defined]
    except RollerPathError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except OSError as exc:
        if exc.errno not in USER_ERRNOS and getattr(exc, "winerror", None) not in (32, 33, 112):
            log.exception("command %s failed", args.command)
            print(f"error: {user_message(exc)}", file=sys.stderr)
            return 1
        # a full or read-only disk is the machine's state, not a bug: say what to do
        log.warning("command %s: %s", args.command, exc, exc_info=True)
        print(f"error: {describe_os_error(exc)}", file=sys.stderr)
        return 2
    except Exception as exc:  # a bug: full details to the log, one line to the user
        log.exception("command %s failed", args.command)
        print(f"error: {user_message(exc)}", file=sys.stderr)
        return 1
