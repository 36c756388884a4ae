"""The thermal speed check (`python -m app bench --thermal`): what the temperatures cost.

One radiometric scene (rendered once into the bench cache: the simulator's video.avi and its
frames16/ of 16-bit PNGs, or a scene folder given with `folder=`) is tracked several ways,
each through the real job set-up (`open_job`), OpenCV single-threaded, best of `repeats` runs:

* `8bit`: the scene's 8-bit video (the simulator's video.avi, a visible-light rendering),
  tracked: the ordinary path;
* `8bit_thermal_view`: the thermal camera's own 8-bit video of the same frames (the 8-bit
  view of the counts written once as MJPG beside them, like a camera's AGC video output):
  the picture the 16-bit runs track, so the tracking costs the same and the difference to
  the 16-bit runs is the 16-bit handling alone;
* `16bit_plain`: the 16-bit PNG frames tracked WITHOUT temperatures (decode, the 8-bit view
  of the counts, tracking);
* `16bit_thermal`: the 16-bit PNG frames tracked WITH temperatures (the thermal recorder on);
* `16bit_thermal_tiff`, `16bit_thermal_png_stored`: the same with the frames as
  uncompressed TIFF and as stored (uncompressed, unfiltered) 16-bit PNG, written once;
* decode alone, per kind of file (the three 16-bit ones and the two 8-bit videos).

CPU milliseconds per frame are `time.process_time()` (every thread of the process, so the
source's decoding thread is counted), wall milliseconds `time.perf_counter()` (on a shared
machine the wall figures vary with the load). The overheads: thermal work = (16bit_thermal -
16bit_plain) / 16bit_plain; 16-bit end to end against both 8-bit videos, and with each side's
decode taken out (the part of a 16-bit PNG frame no code of ours can make free).
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from app.core.evaluation.bench.cases import BenchError, cache_root, native_size, scenario_key
from app.core.evaluation.bench.run import open_case_job, single_threaded, track_job
from app.core.progress import Progress

THERMAL_SCENARIO = "freeway-day-a"
THERMAL_SECONDS = 20.0
REPEATS = 3
# case -> (what it is, source kind, with temperatures)
CASES: dict[str, tuple[str, str, bool]] = {
    "8bit": ("8-bit video (visible)", "video8", False),
    "8bit_thermal_view": ("8-bit video (thermal view)", "view8", False),
    "16bit_plain": ("16-bit PNG, no temperatures", "png16", False),
    "16bit_thermal": ("16-bit PNG, temperatures", "png16", True),
    "16bit_thermal_tiff": ("16-bit TIFF, temperatures", "tiff16", True),
    "16bit_thermal_png_stored": ("16-bit PNG stored, temps", "png16_stored", True),
}
DECODES = (
    ("png16", "decode 16-bit PNG"),
    ("tiff16", "decode 16-bit TIFF"),
    ("png16_stored", "decode 16-bit PNG stored"),
    ("video8", "decode 8-bit video (visible)"),
    ("view8", "decode 8-bit video (thermal)"),
)


def thermal_scene(
    name: str = THERMAL_SCENARIO,
    seconds: float = THERMAL_SECONDS,
    progress: Progress | None = None,
) -> Path:
    """The radiometric scene's folder in the bench cache (rendered on first use)."""
    from app.core.simulate import SCENARIOS, make_scenario, write_scenario
    from app.core.simulate.thermal import write_radiometric

    if name not in SCENARIOS:
        raise BenchError(f"Unknown scenario {name!r}; known: {', '.join(sorted(SCENARIOS))}.")
    width, height = native_size(name)
    options = {"seconds": float(seconds), "width": width, "height": height, "radiometric": True}
    folder = cache_root() / f"{name}-thermal-{int(seconds)}s-{scenario_key(name, options)}"
    if (folder / ".complete").is_file():
        return folder
    if progress:
        progress(None, f"rendering {name} with radiometric frames ({seconds:g} s) ...")
    tmp = folder.with_name(folder.name + f".tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    scenario = make_scenario(name, seconds=seconds, width=width, height=height)
    write_scenario(scenario, tmp)
    write_radiometric(scenario, tmp)
    (tmp / ".complete").write_text(json.dumps(options | {"scenario": name}) + "\n")
    shutil.rmtree(folder, ignore_errors=True)
    os.replace(tmp, folder)
    return folder


def _copy_frames(folder: Path, kind: str) -> Path:
    """The scene's 16-bit frames once more, as uncompressed TIFF (as cameras' SDKs write
    them) or as stored (uncompressed, unfiltered) PNG; written once beside frames16/."""
    name, suffix, params = {
        "tiff16": ("frames16-tiff", ".tif", [cv2.IMWRITE_TIFF_COMPRESSION, 1]),
        "png16_stored": (
            "frames16-stored",
            ".png",
            [cv2.IMWRITE_PNG_COMPRESSION, 0, cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE],
        ),
    }[kind]
    out = folder / name
    if (out / ".complete").is_file():
        return out
    out.mkdir(exist_ok=True)
    for png in sorted((folder / "frames16").glob("*.png")):
        img = cv2.imread(str(png), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise BenchError(f"{png} cannot be read.")
        cv2.imwrite(str(out / (png.stem + suffix)), img, params)
    (out / ".complete").write_text("")
    return out


def _view_video(folder: Path) -> Path:
    """The radiometric source's 8-bit view of the 16-bit frames as an MJPG video like the
    simulator's video.avi, written once."""
    from app.core.frames.radiometric import open_radiometric

    path = folder / "thermal_view8.avi"
    done = folder / "thermal_view8.complete"
    if done.is_file() and path.is_file():
        return path
    src = open_radiometric(folder)
    writer = cv2.VideoWriter(
        str(path), cv2.VideoWriter.fourcc(*"MJPG"), src.fps, src.size or (0, 0), isColor=False
    )
    try:
        for frame in src.frames():
            writer.write(frame.image)
    finally:
        writer.release()
        src.close()
    done.write_text("")
    return path


def _frame_files(folder: Path, kind: str) -> list[Path]:
    if kind == "png16":
        return sorted((folder / "frames16").glob("*.png"))
    sub = _copy_frames(folder, kind)
    return sorted(p for p in sub.iterdir() if p.suffix in (".png", ".tif"))


def _decode_ms(files: list[Path], repeats: int) -> tuple[float, float]:
    """Best CPU and wall ms per file of reading and decoding the files (as the source does)."""
    best_cpu = best_wall = float("inf")
    for _ in range(repeats):
        c0, w0 = time.process_time(), time.perf_counter()
        for p in files:
            img = cv2.imdecode(np.fromfile(str(p), np.uint8), cv2.IMREAD_UNCHANGED)
            if img is None:
                raise BenchError(f"{p} cannot be decoded.")
        best_cpu = min(best_cpu, (time.process_time() - c0) * 1000 / len(files))
        best_wall = min(best_wall, (time.perf_counter() - w0) * 1000 / len(files))
    return best_cpu, best_wall


def _video_decode_ms(path: Path, repeats: int) -> tuple[float, float]:
    from app.core.frames.sources import open_source

    best_cpu = best_wall = float("inf")
    for _ in range(repeats):
        c0, w0 = time.process_time(), time.perf_counter()
        with open_source(path) as src:
            n = sum(1 for _f in src.frames())
        best_cpu = min(best_cpu, (time.process_time() - c0) * 1000 / max(n, 1))
        best_wall = min(best_wall, (time.perf_counter() - w0) * 1000 / max(n, 1))
    return best_cpu, best_wall


def _open(folder: Path, kind: str) -> Any:
    from app.core.frames.radiometric import open_radiometric
    from app.core.frames.sources import open_source

    if kind == "video8":
        return open_source(folder / "video.avi")
    if kind == "view8":
        return open_source(_view_video(folder))
    if kind == "png16":
        return open_radiometric(folder)
    return open_radiometric(_copy_frames(folder, kind))


def _track_ms(
    folder: Path, case: str, repeats: int, preset: str, best: dict[str, Any] | None = None
) -> dict[str, Any]:
    """Best CPU and wall ms per frame of one tracked case (and what it measured), over
    `repeats` runs and the figures `best` holds already."""
    from app.core.evaluation.bench.run import load_job_inputs
    from app.core.thermal.conversion import load_conversion

    camera, ground, setup, _pm = load_job_inputs(folder)
    _label, kind, thermal = CASES[case]
    conversion = load_conversion(folder / "radiometric.yaml") if thermal else None
    best = dict(best or {"cpu_ms": float("inf"), "wall_ms": float("inf")})
    for _ in range(repeats):
        job = open_case_job(
            _open(folder, kind),
            preset,
            camera=camera,
            ground=ground,
            scene=setup,
            radiometric=conversion,
        )
        c0 = time.process_time()
        _est, (wall, _thread_cpu) = track_job(job, collect=False)
        cpu = time.process_time() - c0
        n = max(job.summary.frames, 1)
        if cpu * 1000 / n < best["cpu_ms"]:
            best.update(cpu_ms=cpu * 1000 / n, frames=job.summary.frames)
            rec = getattr(job, "thermal", None)
            if rec is not None:
                best["frames_measured"] = rec.frames
                best["passes_with_temperature"] = int(np.isfinite(rec.results().temp_c).sum())
        best["wall_ms"] = min(best["wall_ms"], wall * 1000 / n)
    if thermal and "frames_measured" not in best:
        raise BenchError(f"The radiometric run {case} gave no temperatures.")
    return {k: round(v, 3) if isinstance(v, float) else v for k, v in best.items()}


def run_thermal_speed(
    folder: Path | None = None,
    scenario: str = THERMAL_SCENARIO,
    seconds: float = THERMAL_SECONDS,
    repeats: int = REPEATS,
    preset: str = "auto",
    progress: Progress | None = None,
    cases: tuple[str, ...] = tuple(CASES),
) -> dict[str, Any]:
    """The measurements and the overheads (module docstring)."""
    if repeats < 1:
        raise BenchError("The thermal speed check needs at least one run per case.")
    folder = Path(folder) if folder is not None else thermal_scene(scenario, seconds, progress)
    for need in ("video.avi", "frames16", "radiometric.yaml", "calibration.yaml", "setup.json"):
        if not (folder / need).exists():
            raise BenchError(
                f"{folder} has no {need}: give a scene written by `python -m app simulate "
                "SCENARIO --radiometric --out DIR`."
            )
    unknown = [c for c in cases if c not in CASES]
    if unknown:
        raise BenchError(
            f"Unknown thermal case(s) {', '.join(unknown)}; known: {', '.join(CASES)}."
        )
    out: dict[str, Any] = {"scene": str(folder), "preset": preset, "repeats": repeats}
    with single_threaded():
        # the cases taken in turn, once per round (a load that changes meanwhile weighs on
        # them alike), the best of the rounds kept
        for _round in range(repeats):
            for case in cases:
                out[case] = _track_ms(folder, case, 1, preset, out.get(case))
        if progress:
            for case in cases:
                r = out[case]
                progress(
                    None, f"{case:26s} {r['cpu_ms']:.2f} ms/frame CPU, {r['wall_ms']:.2f} wall"
                )
        decode = {
            kind: _decode_ms(_frame_files(folder, kind), repeats)
            for kind in ("png16", "tiff16", "png16_stored")
        }
        decode["video8"] = _video_decode_ms(folder / "video.avi", repeats)
        decode["view8"] = _video_decode_ms(_view_video(folder), repeats)
    out["decode"] = {
        k: {"cpu_ms": round(c, 3), "wall_ms": round(w, 3)} for k, (c, w) in decode.items()
    }
    out["overheads_pct"] = overheads({k: out[k]["cpu_ms"] for k in cases}, out["decode"])
    return out


def overheads(cpu: dict[str, float], decode: dict[str, dict[str, float]]) -> dict[str, float]:
    """The overheads in % from the cases' CPU ms per frame (those measured)."""
    dec = {k: v["cpu_ms"] for k, v in decode.items()}

    def pct(x: str, y: str, x_less: float = 0.0, y_less: float = 0.0) -> float | None:
        if x not in cpu or y not in cpu:
            return None
        return round(100.0 * ((cpu[x] - x_less) - (cpu[y] - y_less)) / (cpu[y] - y_less), 1)

    out = {
        "thermal_work": pct("16bit_thermal", "16bit_plain"),
        "16bit_plain_vs_8bit": pct("16bit_plain", "8bit"),
        "16bit_thermal_vs_8bit": pct("16bit_thermal", "8bit"),
        "16bit_thermal_vs_8bit_thermal_view": pct("16bit_thermal", "8bit_thermal_view"),
        # each side's decode taken out: what our code adds beyond decoding
        "16bit_thermal_vs_8bit_thermal_view_decode_aside": pct(
            "16bit_thermal", "8bit_thermal_view", dec["png16"], dec["view8"]
        ),
        "16bit_tiff_thermal_vs_8bit_thermal_view": pct("16bit_thermal_tiff", "8bit_thermal_view"),
        "16bit_png_stored_thermal_vs_8bit_thermal_view": pct(
            "16bit_thermal_png_stored", "8bit_thermal_view"
        ),
        "png_decode_share_of_16bit": (
            round(100.0 * dec["png16"] / cpu["16bit_thermal"], 1)
            if "16bit_thermal" in cpu
            else None
        ),
    }
    return {k: v for k, v in out.items() if v is not None}


def format_thermal_speed(res: dict[str, Any]) -> str:
    """The check as a short table."""
    lines = [
        f"Thermal speed ({res['scene']}, preset {res['preset']}, best of {res['repeats']}; "
        "ms per frame, CPU = all threads of the process)",
        f"  {'case':30s} {'CPU ms':>8s} {'wall ms':>8s}",
    ]
    for case, (label, _kind, _thermal) in CASES.items():
        if case in res:
            r = res[case]
            lines.append(f"  {label:30s} {r['cpu_ms']:8.2f} {r['wall_ms']:8.2f}")
    for key, label in DECODES:
        d = res["decode"][key]
        lines.append(f"  {label:30s} {d['cpu_ms']:8.2f} {d['wall_ms']:8.2f}")
    o = res["overheads_pct"]
    names = {
        "thermal_work": "thermal work (16-bit PNG with vs without temperatures; target <= 20)",
        "16bit_plain_vs_8bit": "16-bit PNG without temperatures vs the visible 8-bit video",
        "16bit_thermal_vs_8bit": "16-bit PNG with temperatures vs the visible 8-bit video",
        "16bit_thermal_vs_8bit_thermal_view": "16-bit PNG with temperatures vs the thermal 8-bit video",
        "16bit_thermal_vs_8bit_thermal_view_decode_aside": "  the same, each side's decode aside",
        "16bit_tiff_thermal_vs_8bit_thermal_view": "16-bit TIFF with temperatures vs the thermal 8-bit video",
        "16bit_png_stored_thermal_vs_8bit_thermal_view": "16-bit stored PNG with temperatures vs the thermal 8-bit video",
        "png_decode_share_of_16bit": "PNG decode's share of a 16-bit PNG frame",
    }
    for key, label in names.items():
        if key in o:
            sign = "" if key == "png_decode_share_of_16bit" else "+"
            lines.append(f"  {label}: {o[key]:{sign}.1f} %")
    if "16bit_thermal" in res:
        r = res["16bit_thermal"]
        lines.append(
            f"  frames read for temperatures: {r.get('frames_measured')} of {r.get('frames')}"
        )
    return "\n".join(lines)
