"""The benchmark: simulated site scenarios through every preset, scored against the truth.

The cases: the four roller sites (each starting off the mat direction: the simulator's seeded
start yaw of 0.4-2 degrees), by day and night, as rendered and with vibration or moving
objects, and the car-like street scenes (city-car: up to 10 m/s and two 90-degree turns at
30 deg/s; city-roller: the same street at roller speeds). Every case reports the per-pass and
cumulative distance errors, the largest lateral error, the pass-map agreement, the heading
error at the first frame (the camera's pan against the picked rectangle) and at the last (after
the turns), the frames the tracker held, and frames per CPU-second. All in the homography's
frame (DESIGN.md, Conventions).

Each case renders a simulator scenario once (cached in user_data_dir()/bench/, keyed by the
scenario, its options and a hash of the simulator's source, so a changed simulator renders
afresh), then runs the real pipeline on its video file, decoding included, exactly as the
`track` command does: `open_source` -> `JobRun` (Tracker -> PassMap). The estimate is scored
with `app.core.evaluation.metrics.evaluate` (DESIGN.md's metrics). OpenCV runs single-threaded
(cv2.setNumThreads(1)) so frames per second are per core.

Also here: a speed check of the high preset at 320x240 and at 1280x720 (an upscaled clip, with
the camera matrix and the ground picks scaled to match) and a memory check that streams a long
synthetic source (a short clip played forwards and backwards, so the roller goes to and fro
like on a site, with no jump at the seams) and samples the resident memory.

Modules: cases (scenarios, variants, presets, the scenario cache), run (one accuracy case,
run_accuracy), perf (speed and memory checks), report (targets and tables), thermal (the
thermal speed check of `bench --thermal`: 8-bit against 16-bit, without and with temperatures).
"""

from app.core.evaluation.bench.cases import (
    CAR_SCENARIOS,
    DEFAULT_SCENARIOS,
    DEFAULT_VARIANTS,
    PRESET_NAMES,
    QUICK_PRESETS,
    QUICK_SCENARIOS,
    QUICK_SECONDS,
    QUICK_VARIANTS,
    SITE_SCENARIOS,
    VARIANTS,
    BenchError,
    Progress,
    cache_root,
    native_size,
    scenario_folder,
    scenario_key,
    simulator_version,
)
from app.core.evaluation.bench.perf import PingPongSource, rss_mb, run_memory, run_speed
from app.core.evaluation.bench.report import (
    TABLE_COLUMNS,
    TABLE_HEADER,
    TARGETS,
    format_memory,
    format_speed,
    format_table,
    is_car_case,
    meets_target,
)
from app.core.evaluation.bench.run import (
    CaseResult,
    held_frames,
    load_job_inputs,
    open_case_job,
    run_accuracy,
    run_case,
    single_threaded,
    track_job,
)

__all__ = [
    "BenchError",
    "CAR_SCENARIOS",
    "CaseResult",
    "DEFAULT_SCENARIOS",
    "DEFAULT_VARIANTS",
    "PRESET_NAMES",
    "PingPongSource",
    "Progress",
    "QUICK_PRESETS",
    "QUICK_SCENARIOS",
    "QUICK_SECONDS",
    "QUICK_VARIANTS",
    "SITE_SCENARIOS",
    "TABLE_COLUMNS",
    "TABLE_HEADER",
    "TARGETS",
    "VARIANTS",
    "cache_root",
    "format_memory",
    "format_speed",
    "format_table",
    "held_frames",
    "is_car_case",
    "load_job_inputs",
    "open_case_job",
    "meets_target",
    "native_size",
    "rss_mb",
    "run_accuracy",
    "run_case",
    "run_memory",
    "run_speed",
    "scenario_folder",
    "scenario_key",
    "simulator_version",
    "single_threaded",
    "track_job",
]
