"""Temperature figures of a tracked run against a simulated scene's temperature truth.

The truth (truth_temperature.csv, `app.core.simulate.thermal`) lists every true pass of every
cell with the cell's true surface temperature then; the estimate (cell_temperatures.csv beside
the trajectory, `app.core.thermal.output`) every estimated pass with its temperature. Passes
are matched by cell and pass number (the k-th pass of a cell in both). Over the matched passes
of mat cells:

* temperature_error_c_p95 / _median: |estimated - true| over the passes that got a temperature;
* cessation_recall_pct: of the truly-below-cessation passes that got a temperature, the share
  flagged below (the recorder's below_cessation flag: colder than cessation + its margin) (cessation_recall_all_pct: of all of them, a pass without one unflagged);
* cessation_false_alarm_pct: of the truly-above passes that got a temperature, the share
  flagged below;
* temperature_coverage_pct: the share of matched passes that got a temperature at all (a cell
  first rolled before the camera saw it ahead gets none).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

TRUTH_FILE = "truth_temperature.csv"


def load_truth(path: Path) -> dict[str, np.ndarray]:
    data = np.genfromtxt(path, delimiter=",", names=True)
    data = np.atleast_1d(data)
    return {name: np.asarray(data[name]) for name in data.dtype.names or ()}


def _keys(x, y, n, cell: float) -> np.ndarray:
    ix = np.rint(np.asarray(x) / cell).astype(np.int64)
    iy = np.rint(np.asarray(y) / cell).astype(np.int64)
    return (iy * (1 << 24) + ix) * 256 + np.asarray(n, np.int64)


def temperature_metrics(
    estimate: dict[str, np.ndarray],
    truth: dict[str, np.ndarray],
    cessation_c: float = 80.0,
    cell_size_m: float = 0.1,
) -> dict[str, Any]:
    on = truth["on_mat"] > 0.5 if "on_mat" in truth else np.ones(truth["x_m"].size, bool)
    tk = _keys(truth["x_m"][on], truth["y_m"][on], truth["pass"][on], cell_size_m)
    tt = truth["temp_c"][on]
    ek = _keys(estimate["x_m"], estimate["y_m"], estimate["pass"], cell_size_m)
    et = estimate["temp_c"]
    _, ti, ei = np.intersect1d(tk, ek, return_indices=True)
    t_true, t_est = tt[ti], et[ei]
    has = np.isfinite(t_est)
    err = np.abs(t_est[has] - t_true[has])
    below = t_true < cessation_c
    if "below_cessation" in estimate:  # the recorder's own flag (cessation + its margin)
        flagged = has & np.asarray(estimate["below_cessation"], bool)[ei]
    else:
        flagged = has & (t_est < cessation_c)

    def pct(a: int, b: int) -> float:
        return round(100.0 * a / b, 2) if b else float("nan")

    out: dict[str, Any] = {
        "temperature_passes_truth": int(tk.size),
        "temperature_passes_matched": int(ti.size),
        "temperature_coverage_pct": pct(int(has.sum()), int(ti.size)),
        "temperature_error_c_p95": round(float(np.percentile(err, 95)), 3)
        if err.size
        else math.nan,
        "temperature_error_c_median": round(float(np.median(err)), 3) if err.size else math.nan,
        "temperature_within_3c_pct": pct(int(np.sum(err <= 3.0)), int(err.size)),
        "cessation_temp_c": cessation_c,
        "cessation_true_below": int(below.sum()),
        # over the passes that got a temperature (the camera saw the cell ahead of the drum)
        "cessation_recall_pct": pct(int(np.sum(flagged & below)), int(np.sum(below & has))),
        "cessation_false_alarm_pct": pct(int(np.sum(flagged & ~below)), int(np.sum(~below & has))),
        # over all matched passes: one without a temperature counts as not flagged
        "cessation_recall_all_pct": pct(int(np.sum(flagged & below)), int(below.sum())),
    }
    return out


def metrics_for(trajectory_csv: Path, truth_dir: Path) -> dict[str, Any] | None:
    """The temperature figures when both the truth and the estimate have temperatures."""
    from app.core.thermal.output import PASS_FILE, load_pass_temperatures

    truth_path = truth_dir / TRUTH_FILE if truth_dir.is_dir() else None
    est_path = Path(trajectory_csv).parent / PASS_FILE
    if truth_path is None or not truth_path.is_file() or not est_path.is_file():
        return None
    cess = 80.0
    cell = 0.1
    with open(est_path, encoding="utf-8") as fh:
        for line in fh:
            if not line.startswith("#"):
                break
            if line.startswith("# cessation_temp_c="):
                cess = float(line.split("=", 1)[1])
            if line.startswith("# cell_size_m="):
                cell = float(line.split("=", 1)[1])
    return temperature_metrics(load_pass_temperatures(est_path), load_truth(truth_path), cess, cell)
