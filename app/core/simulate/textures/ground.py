"""The world-fixed ground: the World container with its pre-filtered levels, the lateral profile and the macro texture."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from app.core.simulate.textures.noise import downsample, fractal_1d, smooth_noise
from app.core.simulate.textures.site import (
    DAY,
    MACRO_RES_M,
    PROFILE_RES_M,
    PROFILE_X0_M,
    PROFILE_X1_M,
    Look,
    Site,
)


# --------------------------------------------------------------------- world
@dataclass
class World:
    site: Site
    look: Look
    lane_width_m: float
    mat_left_x_m: float  # world x of the mat's left edge (= -d1)
    y_range_m: tuple[float, float]  # extent of the macro texture along y
    x_range_m: tuple[float, float]
    profile: np.ndarray  # (1, n, 3) base, grain amplitude, mat share
    macro: np.ndarray  # (rows, cols, 2) pavement detail, mat detail
    grain_a: np.ndarray
    panorama: np.ndarray
    pano_eps_top_rad: float  # elevation of the panorama's top edge (from the cylinder axis)
    pano_res_rad: float
    cylinder_centre: tuple[float, float]
    poles: np.ndarray  # (N, 2) world x, y of pole bases
    # lateral raggedness of the edges and lines along y: (1, n, 2) metres, left / right of the
    # mat's centre line, sampled every RAGGED_RES_M from y_range_m[0]
    ragged: np.ndarray = None  # type: ignore[assignment]  # set by build_world
    _levels: dict = field(default_factory=dict, repr=False)

    def level(self, layer: str, lx: int, ly: int = 0) -> np.ndarray:
        key = (layer, lx, ly)
        img = self._levels.get(key)
        if img is None:
            base = {
                "profile": self.profile,
                "macro": self.macro,
                "grain_a": self.grain_a,
                "ragged": self.ragged,
            }[layer]
            one_d = layer in ("profile", "ragged")
            img = downsample(base, lx, 0 if one_d else ly)
            if one_d:  # two equal rows: bilinear sampling at row 0 then stays inside the table
                img = np.concatenate([img, img], axis=0)
            elif layer == "grain_a":
                # the periodic tile repeated (two periods along, two or three across, to
                # cover the widest band that still shows grain), so that a band's coordinates,
                # shifted by whole periods next to the origin, stay inside and OpenCV takes
                # its fast path
                img = np.tile(img, (2, 2 if lx < 2 else 3))
            img = np.ascontiguousarray(img)
            self._levels[key] = img
        return img

    def surface(self, kind: str) -> tuple[float, float]:
        return self.look.surfaces[kind]


def _build_profile(site: Site, look: Look, mat_left: float, lane_width: float, rng):
    n = int(round((PROFILE_X1_M - PROFILE_X0_M) / PROFILE_RES_M))
    xs = PROFILE_X0_M + (np.arange(n) + 0.5) * PROFILE_RES_M
    base = np.zeros(n, np.float32)
    amp = np.zeros(n, np.float32)
    mat = np.zeros(n, np.float32)
    for x0, x1, kind in site.stripes:
        sel = (xs >= mat_left + x0) & (xs < mat_left + x1)
        b, a = look.surfaces[kind]
        # each stripe varies a little in level across (worn wheel paths, ageing)
        base[sel] = b
        amp[sel] = a
        if kind == "mat":
            mat[sel] = 1.0
    # worn wheel paths on the old lanes: slightly different emissivity / polish
    wheel = 0.0 * xs
    for x0, x1, kind in site.stripes:
        if kind in ("concrete", "asphalt") and x1 - x0 > 2.5:
            for off in (0.9, x1 - x0 - 0.9):
                c = mat_left + x0 + off
                wheel += np.exp(-(((xs - c) / 0.35) ** 2))
    base += (-4.0 if look is DAY else -1.5) * wheel.astype(np.float32)
    # a real mat edge is a rounded taper a few centimetres wide; the old lane's cut edge sharper
    k = np.exp(-0.5 * (np.arange(-8, 9) * PROFILE_RES_M / 0.02) ** 2)
    k /= k.sum()
    base = np.convolve(base, k, mode="same").astype(np.float32)
    amp = np.convolve(amp, k, mode="same").astype(np.float32)
    mat = np.convolve(mat, k, mode="same").astype(np.float32)
    prof = np.stack([base, amp, mat], axis=-1)[None, :, :]
    return np.ascontiguousarray(prof, dtype=np.float32)


def _draw_crack(img, rng, x0, y0, length_px, intensity, thickness=1):
    pts = [(x0, y0)]
    ang = rng.uniform(0, 2 * np.pi)
    for _ in range(int(length_px / 6) + 1):
        ang += rng.normal(0, 0.5)
        x, y = pts[-1]
        pts.append((x + 6 * math.cos(ang), y + 6 * math.sin(ang)))
    arr = np.round(np.array(pts) * 4).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(img, [arr], False, float(intensity), thickness, cv2.LINE_8, shift=2)


@dataclass(frozen=True)
class _MacroGrid:
    """The macro texture's raster: world metres to (fractional) columns and rows."""

    x0: float
    y0: float
    y1: float
    res: float
    rows: int
    cols: int

    def col(self, xw):
        return (xw - self.x0) / self.res

    def row(self, yw):
        return (yw - self.y0) / self.res


def _build_macro(site: Site, look: Look, mat_left: float, lane_width: float, y0, y1, x0, x1, rng):
    res = MACRO_RES_M
    cols = int(round((x1 - x0) / res))
    rows = int(round((y1 - y0) / res))
    g = _MacroGrid(x0, y0, y1, res, rows, cols)
    pav = np.zeros((rows, cols), np.float32)
    kinds: dict[str, list[tuple[float, float]]] = {}
    for a, b, kind in site.stripes:
        kinds.setdefault(kind, []).append((mat_left + a, mat_left + b))
    _macro_mottling(pav, g, look, kinds, rng)
    _macro_slab_joints(pav, g, site, look, kinds, rng)
    _macro_damage(pav, g, site, look, kinds, rng)
    _macro_paint(pav, g, site, look, mat_left, rng)
    matd = _macro_mat(g, look, mat_left, lane_width, rng)
    pav = np.asarray(cv2.GaussianBlur(pav, (0, 0), 0.6), np.float32)
    return np.ascontiguousarray(np.dstack([pav, matd]), dtype=np.float32)


def _macro_mottling(pav, g: _MacroGrid, look: Look, kinds, rng) -> None:
    rows, cols = g.rows, g.cols
    # broad mottling everywhere off the mat (weathering, moisture, shade from sun angle)
    pav += smooth_noise((rows, cols), rng, 40.0) * (look.patch * 0.35)
    pav += smooth_noise((rows, cols), rng, 8.0) * (look.patch * 0.2)
    # grass/gravel: strong clumpy texture
    clump = smooth_noise((rows, cols), rng, 5.0) * (look.surfaces["grass"][1] * 0.6)
    for kind in ("grass", "gravel"):
        for a, b in kinds.get(kind, []):
            c0, c1 = int(max(0, g.col(a))), int(min(cols, g.col(b)))
            if c1 > c0:
                pav[:, c0:c1] += clump[:, c0:c1]


def _macro_slab_joints(pav, g: _MacroGrid, site: Site, look: Look, kinds, rng) -> None:
    col, row, rows = g.col, g.row, g.rows
    # concrete slab joints (transverse, optionally skewed) and longitudinal joints
    for a, b in kinds.get("concrete", []):
        c0, c1 = col(a), col(b)
        if site.transverse_joints_m > 0:
            spacing = site.transverse_joints_m
            y = g.y0 + rng.uniform(0, spacing)
            while y < g.y1:
                r0 = row(y)
                r1 = row(y + site.joint_skew * (b - a))
                p0 = (int(c0 * 4), int(r0 * 4))
                p1 = (int(c1 * 4), int(r1 * 4))
                cv2.line(pav, p0, p1, float(look.joint) * 0.6, 1, cv2.LINE_8, shift=2)
                y += spacing * rng.uniform(0.97, 1.03)
        for xe in (a, b):
            cv2.line(
                pav,
                (int(col(xe) * 4), 0),
                (int(col(xe) * 4), rows * 4),
                float(look.joint) * 0.5,
                1,
                cv2.LINE_8,
                shift=2,
            )


def _macro_damage(pav, g: _MacroGrid, site: Site, look: Look, kinds, rng) -> None:
    col, row, y0, y1 = g.col, g.row, g.y0, g.y1
    # cracks and patches on old pavement
    old_areas = kinds.get("asphalt", []) + kinds.get("concrete", []) + kinds.get("shoulder", [])
    for a, b in old_areas:
        area = (b - a) * (y1 - y0)
        for _ in range(int(area / 100.0 * site.patch_density)):
            w = rng.uniform(0.6, min(3.0, b - a))
            h = rng.uniform(0.8, 6.0)
            xa = rng.uniform(a, max(a, b - w))
            ya = rng.uniform(y0, y1)
            val = look.patch * rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 1.0)
            p0 = (int(col(xa)), int(row(ya)))
            p1 = (int(col(xa + w)), int(row(ya + h)))
            cv2.rectangle(pav, p0, p1, float(val), -1)
            cv2.rectangle(pav, p0, p1, float(look.joint * 0.5), 1)  # the sawn patch outline
        for _ in range(int(area / 100.0 * site.crack_density)):
            xa = rng.uniform(a, b)
            ya = rng.uniform(y0, y1)
            _draw_crack(pav, rng, col(xa), row(ya), rng.uniform(10, 80), look.crack)
        for _ in range(int(area / 100.0 * 0.3)):  # oil and water stains
            cx, cy = int(col(rng.uniform(a, b))), int(row(rng.uniform(y0, y1)))
            axes = (int(rng.uniform(4, 18)), int(rng.uniform(6, 30)))
            cv2.ellipse(pav, (cx, cy), axes, rng.uniform(0, 180), 0, 360, float(look.stain), -1)


def _macro_paint(pav, g: _MacroGrid, site: Site, look: Look, mat_left: float, rng) -> None:
    col, row, y0, y1, rows, cols = g.col, g.row, g.y0, g.y1, g.rows, g.cols
    # dashed paint: 3.05 m dashes, 9.14 m gaps (US interstate), 0.15 m wide
    for xl in site.dashed_lines:
        xa = mat_left + xl
        y = y0 + rng.uniform(0, 12.19)
        while y < y1:
            cv2.rectangle(
                pav,
                (int(col(xa - 0.075)), int(row(y))),
                (int(col(xa + 0.075)), int(row(y + 3.05))),
                float(look.paint),
                -1,
            )
            y += 12.19
    # continuous paint lines, worn: their brightness varies along the line, with small gaps
    for xl in site.solid_lines:
        xa = mat_left + xl
        c0, c1 = int(round(col(xa - 0.075))), int(round(col(xa + 0.075)))
        if c1 <= c0 or c0 < 0 or c1 > cols:
            continue
        wear = smooth_noise((rows, 1), rng, 6.0)[:, 0]
        level = look.paint * np.clip(0.75 + 0.35 * wear, 0.0, 1.2)
        pav[:, c0:c1] += level[:, None].astype(np.float32)
    # rumble strip: grooves every 0.3 m
    if site.rumble_x:
        xa, xb = mat_left + site.rumble_x[0], mat_left + site.rumble_x[1]
        y = y0
        while y < y1:
            cv2.rectangle(
                pav,
                (int(col(xa)), int(row(y))),
                (int(col(xb)), int(row(y + 0.15))),
                float(look.joint * 0.4),
                -1,
            )
            y += 0.3


def _macro_mat(g: _MacroGrid, look: Look, mat_left: float, lane_width: float, rng) -> np.ndarray:
    col, row, y0, y1, rows, cols = g.col, g.row, g.y0, g.y1, g.rows, g.cols
    matd = np.zeros((rows, cols), np.float32)
    # the mat: thermal mottling, longitudinal streaks from the screed, cold spots at truck changes
    matd += smooth_noise((rows, cols), rng, 30.0) * look.mat_mottle
    matd += smooth_noise((rows, cols), rng, 6.0) * (look.mat_mottle * 0.35)
    streak = fractal_1d(cols, rng, octaves=5, base=24).astype(np.float32)
    matd += streak[None, :] * (look.mat_mottle * 0.5)
    y = y0 + rng.uniform(10, 40)
    ma, mb = mat_left, mat_left + lane_width
    while y < y1:
        cx = int(col(rng.uniform(ma + 0.5, mb - 0.5)))
        cy = int(row(y))
        axes = (int(rng.uniform(8, 25)), int(rng.uniform(20, 70)))
        cv2.ellipse(
            matd, (cx, cy), axes, rng.uniform(-10, 10), 0, 360, float(look.mat_cold_spot), -1
        )
        y += rng.uniform(35, 70)
    matd = np.asarray(cv2.GaussianBlur(matd, (0, 0), 3.0), np.float32)
    # the tapered edge of the mat is thinner and cools faster, unevenly along the edge
    xcol = g.x0 + (np.arange(cols) + 0.5) * g.res
    dist_edge = np.minimum(np.abs(xcol - ma), np.abs(xcol - mb))
    zone = np.exp(-dist_edge / 0.12).astype(np.float32)[None, :]
    edge_noise = smooth_noise((rows, cols), rng, 1.5) * 0.6 + smooth_noise((rows, cols), rng, 5.0)
    matd += zone * (look.mat_edge_cooling * (1.0 + 0.5 * edge_noise))
    return matd
