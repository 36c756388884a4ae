"""Helpers the subcommands share: range-checked numeric options and output-path safety.

Numbers: `number("roller_width_m")` is an argparse `type=` that accepts exactly the values the
settings and forms accept (`app.core.settings.RANGES`, the one definition of each range) and
otherwise fails with a message naming the allowed range (argparse prints it, exit 2):

    parser.add_argument("--roller-width", type=number("roller_width_m"), ...)

Outputs: `refuse_overwrite(out, *inputs)` raises an `OutputError` (printed as `error: ...`,
exit 2) when the output is one of the command's inputs, so a mistyped `--out` can never replace
the calibration, the archive or the video it reads.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Iterable
from pathlib import Path

from app.core.errors import OutputError
from app.core.settings import RANGES, Range

PathLike = str | os.PathLike


# ============================================================================ numbers
def number(name: str, label: str | None = None) -> Callable[[str], float | int]:
    """An argparse `type=` for the range `RANGES[name]`; NaN, infinity and text are refused."""
    rng = RANGES[name]
    if label is not None:
        rng = Range(rng.low, rng.high, label, rng.unit, rng.integer, rng.low_open)
    return _parser_for(rng)


def ranged(
    low: float,
    high: float,
    label: str,
    unit: str = "",
    integer: bool = False,
    low_open: bool = False,
) -> Callable[[str], float | int]:
    """An argparse `type=` for a range that is not in `RANGES` (prefer adding it there)."""
    return _parser_for(Range(low, high, label, unit, integer, low_open))


def _parser_for(rng: Range) -> Callable[[str], float | int]:
    def parse(text: str) -> float | int:
        kind = "a whole number" if rng.integer else "a number"
        try:
            value: float | int = float(text)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError(
                f"{rng.label} must be {kind} {rng.describe()}; got {text!r}"
            ) from None
        if rng.integer and value == value and abs(value) != float("inf") and value == int(value):
            value = int(value)
        problem = rng.problem(value)
        if problem:
            raise argparse.ArgumentTypeError(problem)
        return value

    parse.__name__ = rng.label  # argparse names the type in some of its own messages
    return parse


# ============================================================================ outputs
def _normalised(path: PathLike) -> str:
    text = os.path.realpath(os.path.abspath(os.fspath(path)))
    # Windows (and its file systems) ignore case: CAL.YAML is cal.yaml
    return os.path.normcase(text) if sys.platform == "win32" else text


def same_file(a: PathLike, b: PathLike) -> bool:
    """True when `a` and `b` name the same file (links and, on Windows, case included)."""
    try:
        if os.path.exists(a) and os.path.exists(b):
            return os.path.samefile(a, b)
    except (OSError, ValueError):
        pass
    try:
        return _normalised(a) == _normalised(b)
    except (OSError, ValueError):
        return False


def refuse_overwrite(
    out: PathLike | Iterable[PathLike],
    *inputs: PathLike | None,
    option: str = "--out",
) -> None:
    """Raise OutputError when the output (or any of several outputs) is one of the inputs.

    Inputs that are None or empty (an option not given) are skipped; inputs that are not paths
    (a camera index, a glob) simply never match.
    """
    outs = [out] if isinstance(out, str | os.PathLike) else list(out)
    for o in outs:
        for inp in inputs:
            if inp is None or os.fspath(inp) == "":
                continue
            if same_file(o, inp):
                raise OutputError(
                    f"{option} {o} is one of this command's inputs ({inp}); writing there would "
                    "destroy it. Choose another output file name."
                )


def check_output_folder(folder: PathLike, option: str = "--out") -> Path:
    """Refuse an output folder that is an existing file (everything else is created later)."""
    path = Path(folder)
    if path.exists() and not path.is_dir():
        raise OutputError(
            f"{option} {path} is a file, not a folder. Give a folder for the results."
        )
    return path


def add_backend_argument(parser) -> None:
    """`--backend` for the commands that open a camera: the settings' list of capture backends."""
    from app.core.settings import CAMERA_BACKENDS

    parser.add_argument(
        "--backend",
        choices=CAMERA_BACKENDS,
        default=None,
        help="camera capture backend (default: the one in the settings)",
    )
