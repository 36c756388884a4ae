"""Street textures: building facades (window grids), image pyramids, tree sprites and the sky."""

from __future__ import annotations

import math

import cv2
import numpy as np

from app.core.simulate.city.spec import (
    FACADE_RES_M,
    CityLook,
)
from app.core.simulate.textures import smooth_noise


def _facade(
    width_m: float, height_m: float, rng: np.random.Generator, look: CityLook
) -> np.ndarray:
    """A building face (uint8, rows from the top): wall, floors of windows, a ground floor."""
    w = max(8, int(round(width_m / FACADE_RES_M)))
    h = max(8, int(round(height_m / FACADE_RES_M)))
    base = rng.uniform(*look.building)
    img = np.full((h, w), base, np.float32)
    img += smooth_noise((h, w), rng, 40.0) * 6.0
    img += rng.standard_normal((h, w)).astype(np.float32) * rng.uniform(2.0, 7.0)
    if rng.random() < 0.4:  # brick courses
        rows = np.arange(h)
        img[(rows % 2) == 0] -= 4.0
    floor_h = rng.uniform(2.9, 3.6) / FACADE_RES_M
    win_w = rng.uniform(0.9, 1.6) / FACADE_RES_M
    win_h = rng.uniform(1.2, 1.7) / FACADE_RES_M
    pitch = rng.uniform(2.3, 3.6) / FACADE_RES_M
    cols = max(1, int((w - pitch * 0.4) // pitch))
    margin = (w - cols * pitch) / 2.0
    floors = max(1, int(h // floor_h))
    lo, hi = look.window
    for f in range(floors):
        top = h - (f + 1) * floor_h + 0.35 * floor_h
        if top < 2:
            continue
        ground = f == 0
        for c in range(cols):
            left = margin + c * pitch + 0.5 * (pitch - win_w)
            ww = win_w * (1.8 if ground and rng.random() < 0.5 else 1.0)
            hh = win_h * (1.4 if ground else 1.0)
            value = rng.uniform(lo, hi)
            x0, x1 = int(left), int(min(w - 1, left + ww))
            y0, y1 = int(top), int(min(h - 1, top + hh))
            if x1 - x0 < 2 or y1 - y0 < 2:
                continue
            img[y0 - 1 : y1 + 1, x0 - 1 : x1 + 1] = base + 25.0  # frame
            img[y0:y1, x0:x1] = value + rng.standard_normal() * 3.0
            if rng.random() < 0.5:  # a sash bar
                xm = (x0 + x1) // 2
                img[y0:y1, xm : xm + 1] = base + 15.0
    img[:2] = base - 20.0  # the roof edge
    return np.clip(img, 0, 255).astype(np.uint8)


def _pyramid(img: np.ndarray, levels: int = 5) -> list[np.ndarray]:
    out = [img]
    for _ in range(levels):
        h, w = out[-1].shape[:2]
        if h < 4 or w < 4:
            break
        out.append(
            cv2.resize(out[-1], (max(1, w // 2), max(1, h // 2)), interpolation=cv2.INTER_AREA)
        )
    return out


def _tree_sprites(rng: np.random.Generator, look: CityLook, n: int = 4):
    out = []
    size = 96
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32)
    rr = np.hypot(xx - size / 2 + 0.5, yy - size / 2 + 0.5) / (size / 2)
    for _ in range(n):
        edge = (
            smooth_noise((size, size), rng, 6.0) * 0.12
            + smooth_noise((size, size), rng, 2.0) * 0.08
        )
        alpha = np.clip((1.0 - rr + edge) * 6.0, 0.0, 1.0).astype(np.float32)
        leaves = (
            smooth_noise((size, size), rng, 2.5) * 12.0 + smooth_noise((size, size), rng, 9.0) * 8.0
        )
        lit = (1.0 - (yy / size)) * 18.0 * (look.sun > 0)
        value = np.clip(look.tree + leaves + lit, 0, 255).astype(np.float32)
        out.append((value, alpha))
    return out


def _sky(look: CityLook, rng: np.random.Generator):
    """A panorama at infinity: elevation -4..36 degrees, 0.1 degree per pixel."""
    res = math.radians(0.1)
    el_top = math.radians(36.0)
    h, w = 400, 3600
    el = el_top - (np.arange(h) + 0.5) * res
    grad = look.sky_horizon + (look.sky_top - look.sky_horizon) * np.clip(el / el_top, 0, 1) ** 0.7
    img = np.repeat(grad[:, None], w, axis=1).astype(np.float32)
    if look.clouds > 0:
        clouds = smooth_noise((h, w), rng, 60.0) * 0.7 + smooth_noise((h, w), rng, 15.0) * 0.3
        img += (look.clouds * np.clip(clouds, -1.5, 2.5)).astype(np.float32) * (el > 0)[:, None]
    # a far skyline (hills, towers, masts): features at infinity
    prof = smooth_noise((1, w), rng, 300.0)[0] * 0.6 + 1.2
    for _ in range(28):
        c = int(rng.integers(0, w))
        width = int(rng.integers(6, 40))
        prof[c : c + width] += rng.uniform(1.0, 5.0)
    top_rows = (el_top - np.radians(prof)) / res
    rows = np.arange(h)[:, None]
    hill = rows >= top_rows[None, :]
    far = look.sky_horizon * 0.8 + 8.0 * np.sin(np.arange(w) * 0.21)[None, :] * (look.sun > 0)
    img = np.where(hill, far, img).astype(np.float32)
    if look.name == "night":  # distant lit windows
        for _ in range(400):
            r = int(rng.integers(int((el_top - math.radians(3.0)) / res), h))
            c = int(rng.integers(0, w))
            if hill[r, c]:
                img[r, c] = rng.uniform(90, 200)
    return img, el_top, res
