"""The benchmark's targets and its printed tables (accuracy, speed, memory)."""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from app.core.evaluation.bench.run import CaseResult


# ===================================================================== table
def _f(value: Any, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{float(value):.{digits}f}"


TABLE_HEADER = (
    "| scenario | variant | preset | per-pass err mean % | max % | cumulative % | "
    "max lateral m | map exact % | within-1 % | heading err first frame deg | "
    "heading err last frame deg | held frames | frames/s (1 core) | target |"
)
TABLE_COLUMNS = 14


# Issue 15's figures for auto and high. Roller sites: per pass <= 0.5 %, lateral <= 0.10 m,
# map >= 95 % exact, first-frame heading within 0.1 deg; with vibration or moving objects:
# lateral <= 0.15 m and map >= 90 %. Car-like street scenes: distance error <= 5 %, heading
# <= 2 deg after the turns, no frame held (the simulator puts no jump there).
TARGETS = {
    "pass_max_pct": 0.5,
    "lateral_m": 0.10,
    "exact_pct": 95.0,
    "first_heading_deg": 0.1,
    "variant_lateral_m": 0.15,
    "variant_exact_pct": 90.0,
    "car_distance_pct": 5.0,
    "car_heading_deg": 2.0,
}


def is_car_case(scenario: str) -> bool:
    return scenario.startswith("city-")


def meets_target(case: CaseResult) -> bool | None:
    """True/False for auto and high (None for the other presets, which need only not fail)."""
    if case.preset not in ("auto", "high"):
        return None
    if case.error:
        return False
    m = case.metrics
    t = TARGETS
    try:
        if is_car_case(case.scenario):
            return bool(
                m["cumulative_error_pct"] <= t["car_distance_pct"]
                and abs(m["final_heading_error_deg"]) <= t["car_heading_deg"]
                and case.held_frames == 0
            )
        if case.variant == "base":
            return bool(
                m["pass_length_error_pct_max"] <= t["pass_max_pct"]
                and m["max_lateral_error_m"] <= t["lateral_m"]
                and m["passmap_exact_pct"] >= t["exact_pct"]
                and abs(m["first_heading_error_deg"]) <= t["first_heading_deg"]
            )
        return bool(
            m["max_lateral_error_m"] <= t["variant_lateral_m"]
            and m["passmap_exact_pct"] >= t["variant_exact_pct"]
        )
    except (KeyError, TypeError):  # a metric is missing or None (e.g. no complete pass)
        return False


def format_table(cases: Iterable[CaseResult]) -> str:
    lines = [TABLE_HEADER, "|" + "---|" * TABLE_COLUMNS]
    for c in cases:
        m = c.metrics
        if c.error:
            lines.append(
                f"| {c.scenario} | {c.variant} | {c.preset} | failed: {c.error[:60]} "
                + "| " * (TABLE_COLUMNS - 5)
                + "| no |"
            )
            continue
        verdict = {True: "yes", False: "no", None: ""}[meets_target(c)]
        lines.append(
            f"| {c.scenario} | {c.variant} | {c.preset} "
            f"| {_f(m.get('pass_length_error_pct_mean'))} | {_f(m.get('pass_length_error_pct_max'))} "
            f"| {_f(m.get('cumulative_error_pct'))} | {_f(m.get('max_lateral_error_m'), 3)} "
            f"| {_f(m.get('passmap_exact_pct'), 1)} | {_f(m.get('passmap_within1_pct'), 1)} "
            f"| {_f(m.get('first_heading_error_deg'), 3)} "
            f"| {_f(m.get('final_heading_error_deg'), 2)} | {c.held_frames} "
            f"| {c.frames_per_cpu_second:.0f} | {verdict} |"
        )
    return "\n".join(lines)


def format_speed(rows: Iterable[dict]) -> str:
    lines = [
        "| image size | preset | frames | frames per CPU-second (one core, decoding included) "
        "| frames/s wall clock |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        if r.get("error"):
            lines.append(
                f"| {r['size']} | {r['preset']} | {r['frames']} | failed: {r['error'][:50]} | |"
            )
            continue
        lines.append(
            f"| {r['size']} | {r['preset']} | {r['frames']} | {r['frames_per_cpu_second']:.0f} "
            f"| {r['frames_per_second']:.0f} |"
        )
    return "\n".join(lines)


def format_memory(mem: dict) -> str:
    return (
        f"memory over {mem['frames']} frames ({mem['hours_at_fps']} h at the clip's rate): "
        f"RSS start {mem['rss_mb_start']:.0f} MB, middle {mem['rss_mb_middle']:.0f} MB, end "
        f"{mem['rss_mb_end']:.0f} MB (growth {mem['rss_mb_growth_start_to_end']:+.1f} MB), "
        f"{mem['frames_per_second']:.0f} frames/s"
    )
