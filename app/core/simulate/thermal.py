"""Radiometric truth for a simulated roller scene: a cooling mat seen by a 16-bit camera.

The mat was laid by the scene's paver, which passed y = 0 `age_at_start_s` (30 minutes) before
the scene starts and stands, at frame 0, where the scene puts it (45 m beyond the rolled
section, drawn with --moving-objects): the lane behind it was laid at the average speed that
takes (3.6 m/min on freeway-day-a, 8.1 m/min on freeway-night), and the paver goes on at the
scene's paving speed (3.6 m/min). So a point y was laid at t_lay(y) (seconds; negative =
before frame 0), and every rolled cell was laid before the roller reaches it: a roller works
behind its paver. The mat's surface then cools towards the air as a single layer (Newton's
law; a lumped model of one lift):

    T(x, y, t) = T_air + (T_laydown - T_air) * exp(-(t - t_lay(y)) / tau(x))
    tau = rho_c * lift / (h_top + h_base),  h_top = 5.7 + 3.8 * wind + 6 (radiation),

so a thicker lift cools more slowly and wind cools faster; near an edge the mat also loses heat
sideways (tau falls by up to 40 % within ~0.3 m of the edge). Beside the mat lies cold old
pavement, and the sky is cold. A world-fixed detail taken from the 8-bit renderer's texture
(its high-pass, a fraction of a degree per display count) gives the tracker something to
follow; it has zero mean over a few pixels, so a cell's true temperature is the smooth field
at its centre.

The camera reads the apparent temperature (emissivity 0.95 and a reflected sky temperature,
as the recorder undoes them), converts it with a linear counts conversion (radiometric.yaml),
blurs it like the optics and adds 0.05 C of temporal noise (a typical NETD).

`write_radiometric(scenario, out)` writes frames16/frame_NNNNN.png (16-bit), radiometric.yaml,
thermal.json (the scene's thermal figures) and truth_temperature.csv: every pass of every
cell (x_m, y_m, pass, time_s, temp_c), the truth's passes with the cell's true temperature at
that moment; on_mat is 1 for cells at least a cell size inside the mat's edges.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from app.core.fileio import atomic_path, atomic_write_text
from app.core.thermal.conversion import Conversion, save_conversion
from app.core.thermal.passes import pass_table_from_trajectory

RHO_C = 2.0e6  # J / (m^3 K), asphalt mix
FAR_GROUND_M = 4000.0


@dataclass(frozen=True)
class ThermalSpec:
    laydown_c: float = 150.0
    air_c: float = 18.0
    pavement_c: float = 22.0  # the old pavement beside the mat
    sky_c: float = -25.0
    lift_m: float = 0.06
    # age of the mat at y = 0 when the scene starts: the paver laid the lane from there to its
    # position ahead in this time (so the rolled lane spans the cessation temperature)
    age_at_start_s: float = 1800.0
    paving_speed_m_s: float = 0.06  # 3.6 m/min
    wind_m_s: float = 3.0
    base_w_m2k: float = 45.0  # conduction into a cold base
    edge_width_m: float = 0.3
    edge_factor: float = 0.4  # tau is (1 - this) times shorter at the very edge
    emissivity: float = 0.95
    reflected_c: float = -10.0
    detail_c_per_count: float = 0.5
    netd_c: float = 0.05
    gain_c: float = 0.02  # counts conversion
    offset_c: float = -60.0
    min_c: float = -50.0  # calibrated range
    max_c: float = 250.0

    def tau_s(self) -> float:
        h_top = 5.7 + 3.8 * self.wind_m_s + 6.0
        return RHO_C * self.lift_m / (h_top + self.base_w_m2k)

    def conversion(self) -> Conversion:
        lo = int(math.ceil((self.min_c - self.offset_c) / self.gain_c))
        hi = int(math.floor((self.max_c - self.offset_c) / self.gain_c))
        return Conversion.linear(
            self.gain_c,
            self.offset_c,
            min_counts=lo,
            max_counts=hi,
            emissivity=self.emissivity,
            reflected_temp_c=self.reflected_c,
        )


class ThermalScene:
    """The radiometric view of one scenario (app.core.simulate.scenarios.Scenario)."""

    def __init__(self, scenario: Any, spec: ThermalSpec | None = None) -> None:
        self.scenario = scenario
        self.spec = spec or ThermalSpec()
        self.conversion = self.spec.conversion()
        # the paver passed y = 0 age_at_start_s before the scene and stands at the scene's
        # paver position at frame 0 (a scene without one: where paving_speed_m_s took it)
        age = float(self.spec.age_at_start_s)
        self.paver_speed = float(getattr(scenario, "paver_speed_m_s", self.spec.paving_speed_m_s))
        self.paver_y0 = float(getattr(scenario, "paver_y0_m", age * self.spec.paving_speed_m_s))
        self.laying_speed = self.paver_y0 / age if age > 0 else self.paver_speed  # before frame 0
        self.x_left, self.x_right = scenario.mat_edges_x()
        self._rng = np.random.default_rng([int(scenario.seed), 2121])

    # ------------------------------------------------------------------ the field
    def laid_at(self, y: np.ndarray) -> np.ndarray:
        """When the paver laid the mat at y (seconds from frame 0)."""
        d = np.asarray(y, np.float64) - self.paver_y0
        return np.where(d <= 0.0, d / self.laying_speed, d / self.paver_speed)

    def tau(self, x: np.ndarray) -> np.ndarray:
        s = self.spec
        d = np.minimum(np.asarray(x, np.float64) - self.x_left, self.x_right - np.asarray(x))
        return s.tau_s() * (1.0 - s.edge_factor * np.exp(-np.maximum(d, 0.0) / s.edge_width_m))

    def mat_temperature(self, x, y, t_s) -> np.ndarray:
        """True surface temperature of the mat at (x, y) and time t_s (no detail)."""
        s = self.spec
        age = np.maximum(np.asarray(t_s, np.float64) - self.laid_at(y), 0.0)
        return s.air_c + (s.laydown_c - s.air_c) * np.exp(-age / self.tau(x))

    def on_mat(self, x, y, t_s: float) -> np.ndarray:
        x = np.asarray(x)
        inside = (x >= self.x_left) & (x <= self.x_right)
        end = self.scenario.mat_end_y(t_s)
        return inside & (np.asarray(y) < end)

    def surface(self, gx: np.ndarray, gy: np.ndarray, ground: np.ndarray, t_s: float):
        s = self.spec
        temp = np.full(gx.shape, s.sky_c, np.float64)
        mat = ground & self.on_mat(gx, gy, t_s)
        temp[ground] = s.pavement_c
        temp[mat] = self.mat_temperature(gx[mat], gy[mat], t_s)
        return temp

    # ------------------------------------------------------------------ frames
    def render16(self, i: int, grey_radiance: np.ndarray | None = None) -> np.ndarray:
        """Frame i as 16-bit counts."""
        sc = self.scenario
        t = float(sc.truth.time_s[i])
        pose = sc.pose(i)
        ren = sc.renderer
        gx, gy, tt, _ = ren.ground_xy(pose)
        ground = tt < FAR_GROUND_M
        temp = self.surface(gx.astype(np.float64), gy.astype(np.float64), ground, t)
        if grey_radiance is None:
            cv2.setRNGSeed(int((sc.seed * 1_000_003 + i * 7919 + 17) % (2**31 - 1)))
            grey_radiance = ren.render_radiance(pose, t, sc.boxes(t), sc.mat_end_y(t))
        rad = grey_radiance.astype(np.float32)
        detail = rad - cv2.GaussianBlur(rad, (0, 0), 2.0)
        temp = temp + self.spec.detail_c_per_count * detail
        # objects above the ground (paver, worker, poles) stand out as the renderer drew them
        apparent = self.conversion.apparent_from_surface(
            temp, self.spec.emissivity, self.spec.reflected_c
        ).astype(np.float32)
        apparent = np.asarray(cv2.GaussianBlur(apparent, (3, 3), ren.blur_sigma_px), np.float32)
        noise = self._rng.standard_normal(apparent.shape).astype(np.float32) * self.spec.netd_c
        counts = self.conversion.counts_for(apparent + noise)
        return np.clip(np.round(counts), 0, 65535).astype(np.uint16)

    # ------------------------------------------------------------------ truth
    def pass_truth(self) -> dict[str, np.ndarray]:
        """Every true pass of every cell with the cell's true temperature at that moment."""
        sc = self.scenario
        tr = sc.truth
        table = pass_table_from_trajectory(
            tr.time_s, tr.x_m, tr.y_m, tr.heading_deg, sc.passmap_config()
        )
        x, y, t = table.x_m, table.y_m, table.time_s
        on = np.array([bool(self.on_mat(x[k], y[k], t[k])) for k in range(len(table))], bool)
        temp = np.where(on, self.mat_temperature(x, y, t), self.spec.pavement_c)
        # a cell within a cell size of the mat's edge is partly old pavement (and the rendered
        # edge is ragged by a few cm): it is kept with the mat's temperature but not as mat
        inset = table.cell_size_m
        on &= (x >= self.x_left + inset) & (x <= self.x_right - inset)
        return {
            "x_m": x,
            "y_m": y,
            "pass": table.number,
            "time_s": t,
            "temp_c": temp,
            "on_mat": on,
        }


def save_temperature_truth(truth: dict[str, np.ndarray], path: Path) -> Path:
    lines = ["x_m,y_m,pass,time_s,temp_c,on_mat"]
    for x, y, n, t, c, m in zip(
        truth["x_m"], truth["y_m"], truth["pass"], truth["time_s"], truth["temp_c"], truth["on_mat"]
    ):
        lines.append(f"{x:.3f},{y:.3f},{int(n)},{t:.3f},{c:.3f},{int(bool(m))}")
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def check_radiometric(scenario: Any) -> None:
    """Refuse a scene without a mat (the street scenes) before anything is written."""
    from app.core.simulate.scenarios import SimulationError

    if not hasattr(scenario, "mat_edges_x"):
        raise SimulationError(
            f"--radiometric needs a roller scene with a mat being rolled; {scenario.name} is a "
            "street scene. Use one of the freeway-*, county-* or demo-* scenarios."
        )


def write_radiometric(
    scenario: Any,
    out_dir: str | Path,
    spec: ThermalSpec | None = None,
    progress: Callable[[float, str], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> dict[str, Any]:
    """Write frames16/, radiometric.yaml, thermal.json and truth_temperature.csv."""
    from app.core.simulate.scenarios import SimulationCancelled

    check_radiometric(scenario)
    out = Path(out_dir)
    scene = ThermalScene(scenario, spec)
    folder = out / "frames16"
    folder.mkdir(parents=True, exist_ok=True)
    n = scenario.frame_count
    for i in range(n):
        if should_stop is not None and should_stop():
            raise SimulationCancelled(
                f"Writing the radiometric frames of {scenario.name} was stopped."
            )
        img = scene.render16(i)
        ok, buf = cv2.imencode(".png", img)
        if not ok:
            raise OSError(f"cannot encode frame {i}")
        with atomic_path(folder / f"frame_{i:05d}.png") as tmp:
            Path(tmp).write_bytes(buf.tobytes())
        if progress is not None and (i % max(1, n // 50) == 0 or i == n - 1):
            progress((i + 1) / n, f"radiometric frame {i + 1} of {n}")
    save_conversion(scene.conversion, out / "radiometric.yaml")
    truth = scene.pass_truth()
    save_temperature_truth(truth, out / "truth_temperature.csv")
    info = {
        "spec": asdict(scene.spec),
        "tau_s": scene.spec.tau_s(),
        "paver_y0_m": scene.paver_y0,
        "paver_speed_m_s": scene.paver_speed,
        "laying_speed_m_s": scene.laying_speed,
        "mat_x_m": [scene.x_left, scene.x_right],
        "passes": int(len(truth["pass"])),
        "note": "surface temperatures; the truth is the smooth field at each cell centre",
    }
    atomic_write_text(out / "thermal.json", json.dumps(info, indent=2) + "\n")
    return info
