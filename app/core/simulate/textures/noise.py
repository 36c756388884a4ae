"""Seeded noise generators and downsampling shared by the ground and the background textures."""

from __future__ import annotations

import math

import cv2
import numpy as np


# --------------------------------------------------------------------- helpers
def periodic_noise(size: int, rng: np.random.Generator, lo_m: float, hi_m: float, res_m: float):
    """Unit-RMS periodic noise with wavelengths between lo_m and hi_m (band-pass in Fourier)."""
    white = rng.standard_normal((size, size))
    f = np.fft.fftfreq(size, d=res_m)
    fx, fy = np.meshgrid(f, f)
    fr = np.hypot(fx, fy)
    lo_f, hi_f = 1.0 / hi_m, 1.0 / lo_m
    band = np.exp(-((np.log(np.maximum(fr, 1e-9)) - np.log(math.sqrt(lo_f * hi_f))) ** 2) / 0.8)
    band[fr > hi_f * 1.5] = 0.0
    spec = np.fft.fft2(white) * band
    out = np.real(np.fft.ifft2(spec))
    out /= out.std() + 1e-12
    return out.astype(np.float32)


def smooth_noise(shape: tuple[int, int], rng: np.random.Generator, scale_px: float):
    """Unit-RMS smooth noise of the given correlation length (pixels), by upsampling."""
    h, w = shape
    # a dimension of 1 (a profile along one axis) is not stretched
    sh = 1 if h == 1 else max(2, int(h / scale_px) + 3)
    sw = 1 if w == 1 else max(2, int(w / scale_px) + 3)
    small = rng.standard_normal((sh, sw)).astype(np.float32)
    size = (1 if w == 1 else int(sw * scale_px), 1 if h == 1 else int(sh * scale_px))
    big = cv2.resize(small, size, interpolation=cv2.INTER_CUBIC)
    big = big.reshape(size[1], size[0])[:h, :w]
    big -= big.mean()
    return big / (big.std() + 1e-6)


def fractal_1d(n: int, rng: np.random.Generator, octaves: int = 7, base: int = 16) -> np.ndarray:
    """Periodic 1-D fractal noise of length n in [-1, 1]-ish."""
    out = np.zeros(n)
    amp = 1.0
    for o in range(octaves):
        k = base * 2**o
        pts = rng.standard_normal(k)
        xs = np.arange(n) * k / n
        i0 = np.floor(xs).astype(int) % k
        i1 = (i0 + 1) % k
        fr = xs - np.floor(xs)
        fr = fr * fr * (3 - 2 * fr)
        out += amp * (pts[i0] * (1 - fr) + pts[i1] * fr)
        amp *= 0.55
    return out / (np.abs(out).max() + 1e-9)


def downsample(img: np.ndarray, lx: int, ly: int) -> np.ndarray:
    """Box-filtered rip-map level: 2**lx times narrower, 2**ly times shorter."""
    h, w = img.shape[:2]
    nw = max(1, w >> lx)
    nh = max(1, h >> ly)
    if (nw, nh) == (w, h):
        return img
    return cv2.resize(img, (nw, nh), interpolation=cv2.INTER_AREA)
