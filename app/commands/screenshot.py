"""`python -m app screenshot FORM OUT.png`: render a form offscreen to a PNG."""

from __future__ import annotations

import argparse
import os

from app.commands.options import number as in_range

NAME = "screenshot"
HELP = (
    "render a form offscreen to a PNG (startup, help, calibration, homography, tracking, archive)"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("form", help="which form to render")
    parser.add_argument("out", help="PNG file to write")
    parser.add_argument(
        "--width", type=in_range("window_px", "--width"), default=0, help="window width in pixels"
    )
    parser.add_argument(
        "--height",
        type=in_range("window_px", "--height"),
        default=0,
        help="window height in pixels",
    )
    parser.add_argument(
        "--units", choices=("metric", "imperial"), default=None, help="unit system to show"
    )
    parser.add_argument("--night", action="store_true", help="render in night mode")
    parser.add_argument(
        "--palette",
        choices=("standard", "colour-blind"),
        default=None,
        help="pass-count colours to show",
    )


def run(args: argparse.Namespace) -> int:
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    os.environ.setdefault("QT_LOGGING_RULES", "qt.qpa.*=false")
    from app.gui.screenshot import render_form

    path = render_form(
        args.form,
        args.out,
        width=args.width,
        height=args.height,
        units=args.units,
        night=args.night,
        palette=args.palette,
    )
    print(f"wrote {path}")
    return 0
