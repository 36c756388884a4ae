"""The command line: `python -m app COMMAND ...`.

Each subcommand is one module in `app/commands/` that defines
    NAME: str, HELP: str, add_arguments(parser) -> None, run(args) -> int
and is found automatically, so a new capability adds a file and touches nothing else.
A `RollerPathError` is printed as `error: <message>` (exit 2), never as a traceback; anything
unexpected is logged in full and summarised in one line (exit 1).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import pkgutil
import sys
from collections.abc import Sequence
from pathlib import Path

from app import __version__, commands
from app.core.errors import RollerPathError
from app.core.logs import setup_logging, user_message
from app.core.settings import ARCHIVE_SUFFIX

log = logging.getLogger(__name__)


def discover_commands() -> dict[str, object]:
    found = {}
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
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
    for name, module in found.items():
        p = sub.add_parser(
            name, help=module.HELP, description=getattr(module, "DESCRIPTION", module.HELP)
        )
        module.add_arguments(p)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if len(argv) == 1 and argv[0].lower().endswith(ARCHIVE_SUFFIX) and Path(argv[0]).is_file():
        # a job archive double-clicked in the file manager: open it in the archive viewer
        from app.gui.application import run_gui

        return run_gui(archive=Path(argv[0]))
    found = discover_commands()
    parser = build_parser(found)
    args = parser.parse_args(argv)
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
    try:
        return int(found[args.command].run(args) or 0)
    except RollerPathError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug: full details to the log, one line to the user
        log.exception("command %s failed", args.command)
        print(f"error: {user_message(exc)}", file=sys.stderr)
        return 1
