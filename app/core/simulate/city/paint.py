"""Analytic road paint (anti-aliased lane lines, crossings) and object culling and clipping helpers."""

from __future__ import annotations

import math

import numpy as np

from app.core.simulate.city.spec import LANE_HALF_M, NEAR_M
from app.core.simulate.city.world import Road, Solid


# ===================================================================== rendering
def _coverage(c: np.ndarray, f: np.ndarray, c0: float, c1: float) -> np.ndarray:
    """Share of a pixel footprint [c - f/2, c + f/2] inside [c0, c1]."""
    lo = np.maximum(c - 0.5 * f, c0)
    hi = np.minimum(c + 0.5 * f, c1)
    return np.clip((hi - lo) / f, 0.0, 1.0)


def _bounding_spheres(solids: list[Solid]) -> tuple[np.ndarray, np.ndarray]:
    centres = np.zeros((len(solids), 3))
    radii = np.zeros(len(solids))
    for i, sd in enumerate(solids):
        if sd.kind == "tree":
            centres[i] = sd.centre
            radii[i] = sd.radius
        else:
            centres[i] = ((sd.x0 + sd.x1) / 2, (sd.y0 + sd.y1) / 2, (sd.z0 + sd.z1) / 2)
            radii[i] = 0.5 * math.sqrt(
                (sd.x1 - sd.x0) ** 2 + (sd.y1 - sd.y0) ** 2 + (sd.z1 - sd.z0) ** 2
            )
    return centres, radii


def _paint(rd: Road, gx: np.ndarray, gy: np.ndarray, fx: np.ndarray, fy: np.ndarray):
    """Paint coverage (0..1) of one road's markings at ground points (1-D arrays)."""
    a, c = rd.local(gx, gy)
    fc, fa = (fx, fy) if rd.axis == "y" else (fy, fx)
    out = np.zeros(gx.shape, np.float32)
    m0, m1 = rd.marks
    sel = np.flatnonzero((a >= m0 - 4.0) & (a <= m1 + 4.0) & (c > -5.6) & (c < 4.3))
    if sel.size == 0:
        return out
    a, c, fc, fa = a[sel], c[sel], fc[sel], fa[sel]
    along = ((a >= m0) & (a <= m1)).astype(np.float32)
    cov = _coverage(c, fc, LANE_HALF_M - 0.07, LANE_HALF_M + 0.08)  # edge line
    cov += _coverage(c, fc, -5.31, -5.19)  # left edge line
    near = np.abs(c + LANE_HALF_M) < 0.5
    if np.any(near):
        phase = np.mod(a[near] - m0, 9.0)
        dash = _coverage(phase, fa[near], 0.0, 3.0) + _coverage(phase, fa[near], 9.0, 12.0)
        cov[near] += _coverage(c[near], fc[near], -LANE_HALF_M - 0.06, -LANE_HALF_M + 0.06) * dash
    bays = c > 1.8
    if np.any(bays):  # parking bays: short transverse lines every 5.5 m
        cov[bays] += _coverage(np.mod(a[bays] - m0, 5.5), fa[bays], 0.0, 0.1) * _coverage(
            c[bays], fc[bays], 1.9, 4.1
        )
    cov *= along
    for za in rd.zebra_at:  # a zebra crossing: stripes along the road, a repeated pattern
        zone = (a > za - 1.0) & (a < za + 4.0)
        if np.any(zone):
            cz, fz = c[zone], fc[zone]
            zs = _coverage(np.mod(cz + 5.0, 1.0), fz, 0.0, 0.5) * _coverage(cz, fz, -5.0, 1.6)
            cov[zone] += zs * _coverage(a[zone], fa[zone], za, za + 3.0)
    for st in rd.stop_at:
        zone = (a > st - 1.0) & (a < st + 1.5)
        if np.any(zone):
            cov[zone] += _coverage(a[zone], fa[zone], st, st + 0.4) * _coverage(
                c[zone], fc[zone], -LANE_HALF_M, LANE_HALF_M
            )
    out[sel] = np.minimum(cov, 1.0)
    return out


def _clip_near(q: np.ndarray) -> np.ndarray:
    """Clip a polygon (N, 3 camera coordinates) to depth >= NEAR_M."""
    out = []
    n = len(q)
    for i in range(n):
        a, b = q[i], q[(i + 1) % n]
        ina, inb = a[2] >= NEAR_M, b[2] >= NEAR_M
        if ina:
            out.append(a)
        if ina != inb:
            t = (NEAR_M - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out)
