"""Per-row filtered texture bands (rip-map levels) and their samplers for the ground renderer."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import cv2
import numpy as np

from app.core.simulate import textures as tx
from app.core.simulate.textures import World


@dataclass
class _LayerBand:
    """Rows [r0, r1) of one texture layer, sampled at one rip-map level and blended per row
    towards the next coarser level along the road (so the blur grows smoothly with distance
    and no seam shows where the level changes)."""

    r0: int
    r1: int
    res_u: float  # texel size across at this level (metres)
    res_v: float  # texel size along at this level (metres)
    img0: np.ndarray
    img1: np.ndarray | None  # the next coarser level along (None: no blending)
    weight: np.ndarray | None  # (rows, 1) float32 share of img1


def _row_runs(rows: np.ndarray, key: np.ndarray) -> Iterator[tuple[int, int]]:
    """The runs [r0, r1) of consecutive selected rows (`rows` true) with the same key."""
    r = 0
    n = len(rows)
    while r < n:
        if not rows[r]:
            r += 1
            continue
        r1 = r + 1
        while r1 < n and rows[r1] and key[r1] == key[r]:
            r1 += 1
        yield r, r1
        r = r1


def _layer_bands(
    world: World,
    layer: str,
    res: float,
    f_across: np.ndarray,
    f_along: np.ndarray,
    rows: np.ndarray,
    max_u: int,
    max_v: int,
    blend: bool = True,
    blend_below_m: float = 1e9,
) -> list[_LayerBand]:
    """Bands of the profile, ragged or macro layer from the per-row pixel footprint across /
    along the road (metres): the level across is the nearest; along, the finer one blended
    towards the next (up to a texel of `blend_below_m`, the nearest level beyond)."""
    out: list[_LayerBand] = []
    one_d = layer in ("profile", "ragged")
    lam_u = np.log2(np.maximum(f_across, res) / res)
    lam_v = np.log2(np.maximum(f_along, res) / res)
    lu = np.clip(np.floor(lam_u + 0.5), 0, max_u).astype(int)  # texel ~ footprint across
    base_v = np.clip(np.floor(lam_v), 0, max_v).astype(int)
    w_v = np.clip(lam_v - base_v, 0.0, 1.0)
    if not blend:  # nearest level instead
        base_v = np.clip(np.floor(lam_v + 0.5), 0, max_v).astype(int)
    w_v = np.where(base_v >= max_v, 0.0, w_v)
    key = lu * 100 + (base_v if not one_d or layer == "ragged" else 0)
    for r, r1 in _row_runs(rows, key):
        u, v = int(lu[r]), int(base_v[r]) if not one_d or layer == "ragged" else 0
        if layer == "ragged":
            img0 = world.level(layer, v)
            out.append(_LayerBand(r, r1, res, res * 2**v, img0, None, None))
        elif layer == "profile":
            out.append(_LayerBand(r, r1, res * 2**u, res, world.level(layer, u), None, None))
        else:
            img0 = world.level(layer, u, v)
            weight = None
            img1 = None
            if blend and res * 2**v < blend_below_m:
                img1 = world.level(layer, u, v + 1)
                weight = w_v[r:r1].astype(np.float32)[:, None]
            out.append(_LayerBand(r, r1, res * 2**u, res * 2**v, img0, img1, weight))
    return out


@dataclass
class _GrainBand:
    """Rows [r0, r1) of the periodic grain, blended bilinearly between rip-map levels across
    and along the road (per row), so that its sharpness changes smoothly in both directions."""

    r0: int
    r1: int
    res_u: float  # texel size across / along at the finer levels (metres)
    res_v: float
    imgs: dict  # (du, dv) in {0,1}^2 -> (image or None when averaged out, period (u, v))
    w_u: np.ndarray  # (rows, 1) share of the coarser level across
    w_v: np.ndarray  # (rows, 1) share of the coarser level along


def _grain_bands(world: World, f_across, f_along, rows) -> list[_GrainBand]:
    res = tx.GRAIN_A_RES_M
    lam_u = np.log2(np.maximum(f_across, res) / res)
    lam_v = np.log2(np.maximum(f_along, res) / res)
    lu = np.clip(np.floor(lam_u), 0, 8).astype(int)
    lv = np.clip(np.floor(lam_v), 0, 8).astype(int)
    wu = np.clip(lam_u - lu, 0.0, 1.0)
    wv = np.clip(lam_v - lv, 0.0, 1.0)
    out = []
    for r, r1 in _row_runs(rows, lu * 16 + lv):  # lu, lv <= 8: one key per pair
        u, v = int(lu[r]), int(lv[r])
        imgs = {}
        for du in (0, 1):
            for dv in (0, 1):
                img = world.level("grain_a", u + du, v + dv)
                period = (max(1, tx.GRAIN_SIZE >> (u + du)), max(1, tx.GRAIN_SIZE >> (v + dv)))
                # below ~0.1 (about one count) the grain is lost in the sensor noise
                imgs[(du, dv)] = (img if img.std() >= 0.12 else None, period)
        if any(im is not None for im, _ in imgs.values()):
            out.append(
                _GrainBand(
                    r,
                    r1,
                    res * 2**u,
                    res * 2**v,
                    imgs,
                    wu[r:r1].astype(np.float32)[:, None],
                    wv[r:r1].astype(np.float32)[:, None],
                )
            )
    return out


def _sample_grain(b: _GrainBand, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    u0 = x * (1.0 / b.res_u)
    v0 = y * (1.0 / b.res_v)
    coarse_u = u0 * 0.5 - 0.25
    coarse_v = v0 * 0.5 - 0.25
    parts: dict[tuple[int, int], np.ndarray | None] = {}
    for (du, dv), (img, period) in b.imgs.items():
        if img is None:
            parts[(du, dv)] = None
            continue
        parts[(du, dv)] = _remap_periodic(
            img, (coarse_u if du else u0).copy(), (coarse_v if dv else v0).copy(), period
        )

    def lerp(a, c, w):
        if a is None and c is None:
            return None
        if a is None:
            return c * w
        if c is None:
            return a * (1.0 - w)
        return a + w * (c - a)

    fine = lerp(parts[(0, 0)], parts[(1, 0)], b.w_u)
    coarse = lerp(parts[(0, 1)], parts[(1, 1)], b.w_u)
    g = lerp(fine, coarse, b.w_v)
    return g if g is not None else np.zeros_like(u0)


def _remap_periodic(tex: np.ndarray, u: np.ndarray, v: np.ndarray, period: tuple[int, int]):
    """Sample a periodic texture (several periods tiled): coordinates are first shifted by
    whole periods next to the origin, so that OpenCV's fast in-range path serves nearly all
    pixels (its border path is several times slower)."""
    pu, pv = period
    u -= math.floor(float(u.min()) / pu) * pu
    v -= math.floor(float(v.min()) / pv) * pv
    return cv2.remap(tex, u, v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)


def _blend_rows(a: np.ndarray, b: np.ndarray | None, w: np.ndarray) -> np.ndarray:
    if a.ndim == 3:
        w = w[..., None]
    if b is None:
        return a * (1.0 - w)
    return a + w * (b - a)
