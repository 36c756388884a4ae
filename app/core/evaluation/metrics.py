"""Trajectories and the accuracy metrics of RollerPath (one definition for tests, bench, CLI).

The metrics follow DESIGN.md ("Metrics"):
- the truth is split into passes at direction reversals (the sign of the motion along the
  roller's heading; standing still belongs to the pass in progress);
- per-pass distance error = |estimated path length - true path length| / true path length, over
  the frames of each true pass; cumulative error = the same over the whole run;
- ATE = RMS of the position error over all matched frames, without any re-alignment (both
  trajectories start at the origin of the ground frame);
- max lateral error = the largest |x_est - x_true|;
- heading errors = heading_est - heading_true, wrapped to +-180, at the first matched frame
  (the camera's pan against the picked rectangle: the truth's is the start yaw, not zero), at
  the last one (after the turns), and the largest over all frames; both headings are in the
  homography's frame (DESIGN.md, Conventions);
- pass-map agreement = share of the cells the truth rolled where the estimated count equals the
  true count (exact) or differs by at most one (within 1), via `passmap.compare_grids`.
Estimate and truth are matched by frame number.
"""

from __future__ import annotations

import csv
import io
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from app.core.errors import RollerPathError
from app.core.fileio import atomic_write_text
from app.core.trajectory import POSE_COLUMNS

# A true pass shorter than this (metres) is a manoeuvre, not a pass: left out of per-pass errors.
MIN_PASS_LENGTH_M = 1.0
# Steps shorter than this (metres) count as standing still when finding reversals.
_STILL_STEP_M = 1e-4


class TrajectoryError(RollerPathError):
    """A trajectory file is missing, malformed, or does not fit the other trajectory."""


@dataclass
class Trajectory:
    frame: np.ndarray
    time_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    heading_deg: np.ndarray
    # Further per-frame columns (speed, pass index, ...), written after the standard ones.
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.frame = np.asarray(self.frame, dtype=np.int64).reshape(-1)
        n = len(self.frame)
        for name in POSE_COLUMNS[1:]:
            arr = np.asarray(getattr(self, name), dtype=np.float64).reshape(-1)
            if len(arr) != n:
                raise TrajectoryError(
                    f"Trajectory column {name} has {len(arr)} values but there are {n} frames."
                )
            setattr(self, name, arr)
        extra = {}
        for key, value in self.extra.items():
            arr = np.asarray(value).reshape(-1)
            if len(arr) != n:
                raise TrajectoryError(
                    f"Trajectory column {key} has {len(arr)} values but there are {n} frames."
                )
            extra[str(key)] = arr
        self.extra = extra

    def __len__(self) -> int:
        return len(self.frame)

    def path_length_m(self) -> float:
        return float(np.sum(np.hypot(np.diff(self.x_m), np.diff(self.y_m))))

    def slice(self, start: int, stop: int) -> Trajectory:
        return Trajectory(
            self.frame[start:stop],
            self.time_s[start:stop],
            self.x_m[start:stop],
            self.y_m[start:stop],
            self.heading_deg[start:stop],
            {k: v[start:stop] for k, v in self.extra.items()},
        )

    def subset(self, index: np.ndarray) -> Trajectory:
        return Trajectory(
            self.frame[index],
            self.time_s[index],
            self.x_m[index],
            self.y_m[index],
            self.heading_deg[index],
            {k: v[index] for k, v in self.extra.items()},
        )


# --------------------------------------------------------------------- files
def _format(value) -> str:
    if isinstance(value, np.integer | int):
        return str(int(value))
    v = float(value)
    if not math.isfinite(v):
        return "nan"
    return f"{v:.6f}".rstrip("0").rstrip(".") if abs(v) < 1e12 else repr(v)


def trajectory_to_csv(traj: Trajectory) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(list(POSE_COLUMNS) + list(traj.extra))
    cols = [traj.frame, traj.time_s, traj.x_m, traj.y_m, traj.heading_deg] + list(
        traj.extra.values()
    )
    for row in zip(*cols):
        writer.writerow([_format(v) for v in row])
    return buf.getvalue()


def save_trajectory(traj: Trajectory, path: str | os.PathLike) -> Path:
    """Write the trajectory CSV atomically (standard columns first, extras after)."""
    path = Path(path)
    atomic_write_text(path, trajectory_to_csv(traj))
    return path


MAX_TIME_S = 1e7  # about 115 days
MAX_COORD_M = 1e6  # 1,000 km from the job's origin


def load_trajectory(path: str | os.PathLike) -> Trajectory:
    """Read a trajectory CSV; a TrajectoryError names the problem (file, line, column)."""
    path = Path(path)
    if not path.is_file():
        raise TrajectoryError(f"The trajectory file {path} does not exist.")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise TrajectoryError(f"The trajectory file {path} cannot be read: {exc}") from exc
    rows = [r for r in csv.reader(io.StringIO(text)) if r and any(c.strip() for c in r)]
    if not rows:
        raise TrajectoryError(f"The trajectory file {path} is empty.")
    header = [c.strip() for c in rows[0]]
    missing = [c for c in POSE_COLUMNS if c not in header]
    if missing:
        raise TrajectoryError(
            f"The trajectory file {path} lacks the column(s) {', '.join(missing)}; a trajectory "
            f"CSV starts with the header {','.join(POSE_COLUMNS)}."
        )
    if len(rows) < 2:
        raise TrajectoryError(f"The trajectory file {path} has a header but no frames.")
    data: dict[str, list[float]] = {name: [] for name in header}
    for line_no, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise TrajectoryError(
                f"Line {line_no} of {path} has {len(row)} values but the header has "
                f"{len(header)} columns."
            )
        for name, cell in zip(header, row):
            try:
                data[name].append(float(cell))
            except ValueError:
                if name in POSE_COLUMNS:
                    raise TrajectoryError(
                        f"Line {line_no} of {path}: {name} = {cell!r} is not a number."
                    ) from None
                data[name].append(float("nan"))
    frames = np.asarray(data["frame"])
    if not np.all(np.isfinite(frames)) or np.any(frames != np.round(frames)):
        raise TrajectoryError(f"The frame column of {path} must hold whole numbers.")
    if np.any(np.diff(frames) <= 0):
        bad = int(np.argmax(np.diff(frames) <= 0)) + 3
        raise TrajectoryError(f"The frame numbers in {path} must increase (line {bad} does not).")
    # Finite is not enough: a coordinate of 1e308 overflows every distance computed from it.
    # No job is longer than a few days, nor a site wider than a few hundred kilometres.
    for name, limit in (("time_s", MAX_TIME_S), ("x_m", MAX_COORD_M), ("y_m", MAX_COORD_M)):
        col = np.asarray(data[name])
        ok = np.isfinite(col) & (np.abs(col) <= limit)
        if not np.all(ok):
            bad = int(np.argmin(ok)) + 2
            raise TrajectoryError(
                f"Line {bad} of {path}: {name} = {col[bad - 2]!r} is not a finite number "
                f"within +-{limit:g}."
            )
    if not np.all(np.isfinite(data["heading_deg"])):
        bad = int(np.argmin(np.isfinite(data["heading_deg"]))) + 2
        raise TrajectoryError(f"Line {bad} of {path}: heading_deg is not a finite number.")
    extra = {name: np.asarray(values) for name, values in data.items() if name not in POSE_COLUMNS}
    return Trajectory(
        frames.astype(np.int64),
        np.asarray(data["time_s"]),
        np.asarray(data["x_m"]),
        np.asarray(data["y_m"]),
        np.asarray(data["heading_deg"]),
        extra,
    )


# --------------------------------------------------------------------- passes
def split_passes(truth: Trajectory) -> list[tuple[int, int]]:
    """Passes of a trajectory as (first, last) sample indices, split at direction reversals.

    The direction of a step is the sign of its displacement along the heading; steps of
    standing still belong to the pass in progress. Consecutive passes share the reversal sample.
    """
    n = len(truth)
    if n < 2:
        return []
    dx = np.diff(truth.x_m)
    dy = np.diff(truth.y_m)
    h = np.radians(truth.heading_deg[:-1])
    along = -np.sin(h) * dx + np.cos(h) * dy
    step = np.hypot(dx, dy)
    sign = np.where(step > _STILL_STEP_M, np.sign(along), 0.0)
    passes: list[tuple[int, int]] = []
    start = 0
    current = 0.0
    last_moving = 0
    for i, s in enumerate(sign):
        if s == 0:
            continue
        if current == 0:
            current = s
        elif s != current:
            # the reversal: the last moving sample of the old direction
            end = last_moving + 1
            passes.append((start, end))
            start = end
            current = s
        last_moving = i
    passes.append((start, n - 1))
    return [(a, b) for a, b in passes if b > a]


def _step_lengths(traj: Trajectory) -> np.ndarray:
    return np.hypot(np.diff(traj.x_m), np.diff(traj.y_m))


def wrap_deg(angle: float | np.ndarray) -> float | np.ndarray:
    return (np.asarray(angle) + 180.0) % 360.0 - 180.0


@dataclass
class PassError:
    index: int  # 1-based
    first_frame: int
    last_frame: int
    true_length_m: float
    estimated_length_m: float
    error_pct: float


@dataclass
class Metrics:
    frames_matched: int
    frames_truth: int
    frames_estimate: int
    true_length_m: float
    estimated_length_m: float
    passes: list[PassError]
    pass_length_error_pct_mean: float
    pass_length_error_pct_max: float
    cumulative_error_pct: float
    ate_m: float
    max_lateral_error_m: float
    final_position_error_m: float
    final_heading_error_deg: float
    passmap_exact_pct: float
    passmap_within1_pct: float
    first_heading_error_deg: float = float("nan")
    max_heading_error_deg: float = float("nan")

    def as_dict(self) -> dict:
        out = {
            "pass_length_error_pct_mean": self.pass_length_error_pct_mean,
            "pass_length_error_pct_max": self.pass_length_error_pct_max,
            "cumulative_error_pct": self.cumulative_error_pct,
            "ate_m": self.ate_m,
            "max_lateral_error_m": self.max_lateral_error_m,
            "first_heading_error_deg": self.first_heading_error_deg,
            "final_heading_error_deg": self.final_heading_error_deg,
            "max_heading_error_deg": self.max_heading_error_deg,
            "final_position_error_m": self.final_position_error_m,
            "passmap_exact_pct": self.passmap_exact_pct,
            "passmap_within1_pct": self.passmap_within1_pct,
            "true_length_m": self.true_length_m,
            "estimated_length_m": self.estimated_length_m,
            "passes": len(self.passes),
            "frames_matched": self.frames_matched,
            "frames_truth": self.frames_truth,
            "frames_estimate": self.frames_estimate,
            "per_pass": [
                {
                    "pass": p.index,
                    "first_frame": p.first_frame,
                    "last_frame": p.last_frame,
                    "true_length_m": _clean(p.true_length_m),
                    "estimated_length_m": _clean(p.estimated_length_m),
                    "error_pct": _clean(p.error_pct),
                }
                for p in self.passes
            ],
        }
        return {k: (_clean(v) if not isinstance(v, list) else v) for k, v in out.items()}

    def table(self) -> str:
        """A readable multi-line summary."""
        lines = [
            f"frames matched          {self.frames_matched} of {self.frames_truth} (truth), "
            f"{self.frames_estimate} (estimate)",
            f"path length             {self.estimated_length_m:.2f} m estimated, "
            f"{self.true_length_m:.2f} m true",
            f"cumulative error        {self.cumulative_error_pct:.2f} %",
            f"per-pass error          mean {self.pass_length_error_pct_mean:.2f} %, "
            f"max {self.pass_length_error_pct_max:.2f} % over {len(self.passes)} passes",
            f"ATE (RMS position)      {self.ate_m:.3f} m",
            f"max lateral error       {self.max_lateral_error_m:.3f} m",
            f"final position error    {self.final_position_error_m:.3f} m",
            f"heading error           first frame {self.first_heading_error_deg:+.3f} deg, "
            f"last {self.final_heading_error_deg:+.2f} deg, largest "
            f"{self.max_heading_error_deg:.2f} deg",
            f"pass map agreement      {self.passmap_exact_pct:.1f} % exact, "
            f"{self.passmap_within1_pct:.1f} % within +-1 pass",
        ]
        if self.passes:
            lines.append("")
            lines.append(" pass  frames          true m    est. m   error %")
            for p in self.passes:
                lines.append(
                    f" {p.index:4d}  {p.first_frame:6d}-{p.last_frame:<6d}  {p.true_length_m:8.2f}"
                    f"  {p.estimated_length_m:8.2f}  {p.error_pct:8.2f}"
                )
        return "\n".join(lines)


def _clean(value):
    if isinstance(value, float | np.floating):
        v = float(value)
        return round(v, 6) if math.isfinite(v) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def match_frames(estimate: Trajectory, truth: Trajectory) -> tuple[Trajectory, Trajectory]:
    """The samples of both trajectories at the frame numbers they share, in order."""
    common, ie, it = np.intersect1d(estimate.frame, truth.frame, return_indices=True)
    if len(common) < 2:
        raise TrajectoryError(
            "The estimate and the truth share "
            f"{len(common)} frame number(s) (estimate frames {_span(estimate)}, truth frames "
            f"{_span(truth)}); evaluate a trajectory of the same video against its truth."
        )
    return estimate.subset(ie), truth.subset(it)


def _span(traj: Trajectory) -> str:
    if len(traj) == 0:
        return "none"
    return f"{int(traj.frame[0])}-{int(traj.frame[-1])}"


def evaluate(estimate: Trajectory, truth: Trajectory, passmap_config=None) -> Metrics:
    """All metrics of DESIGN.md for an estimated trajectory against the truth."""
    from app.core.passmap import PassMapConfig, compare_grids, passmap_from_trajectory

    if passmap_config is None:
        passmap_config = PassMapConfig()
    est, tru = match_frames(estimate, truth)
    step_t = _step_lengths(tru)
    step_e = _step_lengths(est)
    true_len = float(step_t.sum())
    est_len = float(step_e.sum())
    passes = []
    for k, (a, b) in enumerate(split_passes(tru), start=1):
        lt = float(step_t[a:b].sum())
        if lt < MIN_PASS_LENGTH_M:
            continue
        le = float(step_e[a:b].sum())
        passes.append(
            PassError(k, int(tru.frame[a]), int(tru.frame[b]), lt, le, 100.0 * abs(le - lt) / lt)
        )
    for i, p in enumerate(passes, start=1):
        p.index = i
    errs = np.array([p.error_pct for p in passes]) if passes else np.zeros(0)
    ex = est.x_m - tru.x_m
    ey = est.y_m - tru.y_m
    ate = float(np.sqrt(np.mean(ex**2 + ey**2)))
    grid_t = passmap_from_trajectory(tru.x_m, tru.y_m, tru.heading_deg, passmap_config).grid()
    grid_e = passmap_from_trajectory(est.x_m, est.y_m, est.heading_deg, passmap_config).grid()
    exact, within1 = compare_grids(grid_t, grid_e)
    dh = np.asarray(wrap_deg(est.heading_deg - tru.heading_deg), dtype=float)
    return Metrics(
        frames_matched=len(tru),
        frames_truth=len(truth),
        frames_estimate=len(estimate),
        true_length_m=true_len,
        estimated_length_m=est_len,
        passes=passes,
        pass_length_error_pct_mean=float(errs.mean()) if errs.size else float("nan"),
        pass_length_error_pct_max=float(errs.max()) if errs.size else float("nan"),
        cumulative_error_pct=100.0 * abs(est_len - true_len) / true_len
        if true_len > 0
        else float("nan"),
        ate_m=ate,
        max_lateral_error_m=float(np.max(np.abs(ex))),
        final_position_error_m=float(math.hypot(ex[-1], ey[-1])),
        final_heading_error_deg=float(dh[-1]),
        passmap_exact_pct=float(exact),
        passmap_within1_pct=float(within1),
        first_heading_error_deg=float(dh[0]),
        max_heading_error_deg=float(np.max(np.abs(dh))),
    )


__all__ = [
    "Metrics",
    "PassError",
    "Trajectory",
    "TrajectoryError",
    "evaluate",
    "load_trajectory",
    "match_frames",
    "save_trajectory",
    "split_passes",
    "trajectory_to_csv",
]
