"""`python -m app evaluate TRAJECTORY.csv --truth DIR`: score a trajectory against the truth."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

NAME = "evaluate"
HELP = "compare an estimated trajectory with a simulated scene's truth (metrics of DESIGN.md)"
DESCRIPTION = (
    "Compare a trajectory CSV (frame,time_s,x_m,y_m,heading_deg) with the truth of a scene "
    "folder written by `simulate` (truth.csv, setup.json): per-pass and cumulative distance "
    "error, ATE, maximum lateral error, final heading error and pass-map agreement. Frames are "
    "matched by number."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("trajectory", help="estimated trajectory CSV")
    parser.add_argument(
        "--truth",
        required=True,
        metavar="DIR",
        help="scene folder with truth.csv (and setup.json), or a truth CSV",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def load_truth(path: Path):
    """(truth trajectory, pass-map config) from a scene folder or a truth CSV."""
    from app.core.errors import RollerPathError
    from app.core.evaluation.metrics import load_trajectory
    from app.core.passmap import PassMapConfig

    path = Path(path)
    setup = {}
    if path.is_dir():
        csv_path = path / "truth.csv"
        if not csv_path.is_file():
            raise RollerPathError(
                f"The folder {path} has no truth.csv; give a folder written by `simulate`."
            )
        setup_path = path / "setup.json"
        if setup_path.is_file():
            try:
                setup = json.loads(setup_path.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise RollerPathError(f"The file {setup_path} is not valid JSON: {exc}") from exc
            if not isinstance(setup, dict):
                raise RollerPathError(f"The file {setup_path} does not hold a JSON object.")
    else:
        csv_path = path
    truth = load_trajectory(csv_path)
    try:
        config = PassMapConfig(
            cell_size_m=float(setup.get("cell_size_m", 0.1)),
            roller_width_m=float(setup.get("roller_width_m", 2.0)),
            required_passes=int(setup.get("required_passes", 4)),
            reference_offset_m=float(setup.get("reference_offset_m", 0.0)),
        )
    except (TypeError, ValueError) as exc:
        raise RollerPathError(f"setup.json in {path} has an invalid pass-map value: {exc}") from exc
    return truth, config


def run(args: argparse.Namespace) -> int:
    from app.core.evaluation.metrics import evaluate, load_trajectory

    truth, config = load_truth(Path(args.truth))
    estimate = load_trajectory(args.trajectory)
    metrics = evaluate(estimate, truth, config)
    from app.core.thermal.evaluate import metrics_for  # temperatures, when both sides have them

    thermal = metrics_for(Path(args.trajectory), Path(args.truth))
    if args.json:
        print(json.dumps({**metrics.as_dict(), **(thermal or {})}))
    else:
        print(metrics.table())
        for key, value in (thermal or {}).items():
            print(f"{key:34s}{value}")
    return 0
