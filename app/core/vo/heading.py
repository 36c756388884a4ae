"""Heading of the roller: from distant (sky) features, from the mat edges, fused.

* **Sky features** (dissertation eq. 27): a distant feature's azimuth changes by the roller's
  change of heading; translation barely moves it. Azimuths are taken in the level ground frame
  (see `vo_geometry`), positive to the right, so turning left (heading +) moves every distant
  azimuth by +dheading. Forward motion makes features off the axis drift outwards by about
  (dy / r) sin(az) cos(az); a robust fit of dheading + c sin(2 az) removes that bias when the
  sky has features on both sides.
* **Mat edges** (dissertation eq. 28-30, done better): Canny + probabilistic Hough in the ground
  region give line segments. Mapped to the top-down (ground) view, a mat edge is a straight line
  along the set-up's forward axis (the homography's rectangle lies on the two edges, so in the
  set-up frame the edges are the lines x = -d1 and x = W - d1). In the camera's ground frame the
  edge's direction is (sin heading, cos heading) and its perpendicular offset is
  edge_x - camera_x: one visible edge gives the absolute heading and the absolute lateral
  position. That stops heading drift while an edge is in view.
* **Fusion**: the per-frame relative rotations (sky features, the rigid fit of the ground
  features, edge angle changes) go into one pool; its weighted median is the frame's rotation
  (the dissertation's pooled median, with weights so that one noisy edge cannot outvote sixty
  sky features). The absolute edge measurements then pull heading and lateral position towards
  the mat in a complementary filter, with a small gain, so the edge's pixel noise is averaged
  over many frames and never jumps the pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.core.vo.matedges import (  # noqa: F401 - the mat-edge names, also importable here
    EdgeFix,
    EdgeTrace,
    detect_edge_segments,
    edge_band_mask,
    measure_edges,
    trace_edges,
    vanishing_pitch,
)
from app.core.vo.robust import median, trimmed_lstsq


# ============================================================================ pooling
def weighted_median(values: np.ndarray, weights: np.ndarray) -> float:
    """The weighted median (NaN for an empty pool)."""
    values = np.asarray(values, np.float64)
    weights = np.asarray(weights, np.float64)
    if not len(values):
        return float("nan")
    order = np.argsort(values)
    cw = np.cumsum(weights[order])
    k = int(np.searchsorted(cw, 0.5 * cw[-1]))
    return float(values[order][min(k, len(values) - 1)])


# ============================================================================ sky
@dataclass
class SkyRotation:
    dheading_rad: float  # NaN when not measurable
    per_feature_rad: np.ndarray  # debiased azimuth changes (for the pool)
    sigma_rad: float  # standard error of dheading
    dpitch_rad: float  # common change of elevation (camera pitching up = +)
    droll_rad: float  # roll change estimate
    n: int
    sigma_pitch_rad: float = float("nan")  # standard errors of the two (NaN: not measured)
    sigma_roll_rad: float = float("nan")
    inv_dist: float = float("nan")  # common forward-step / distance of the features (or NaN)


def sky_rotation(
    az0: np.ndarray,
    el0: np.ndarray,
    az1: np.ndarray,
    el1: np.ndarray,
    min_features: int = 4,
    cos_tilt: float = 1.0,
    el_parallax: np.ndarray | None = None,
    travel_az: float = 0.0,
) -> SkyRotation:
    """Rotation of the camera between two frames from distant features' level-frame angles.

    Pitch (about the camera's x axis) lifts a ray at azimuth az by cos(az) times the angle;
    roll (about the optical axis, tilted down by the camera's tilt t) lifts it by
    -cos(t) sin(az) times the angle. Away from the image centre those factors are several per
    cent from 1, as much as the per-frame jitter budget.

    Coming closer lifts a feature above the horizon (by sin(el) cos(el) cos(az) step / D):
    `el_parallax` is that lift per feature when the caller knows each one's distance; else
    the features' common inverse distance, from their outward azimuth drift, stands in."""
    n = len(az0)
    nan = float("nan")
    if n < min_features:
        return SkyRotation(nan, np.zeros(0), nan, nan, nan, n)
    daz = az1 - az0
    med = float(median(daz))
    mad = float(median(np.abs(daz - med))) + 1e-6
    keep = np.abs(daz - med) < 4.0 * 1.4826 * mad + 2e-4
    daz_k, az_k = daz[keep], az0[keep]
    # Forward-motion parallax: outward drift ~ sin(2 az'), az' the azimuth from the direction
    # of travel (`travel_az`: the roller's axis is rarely the set-up's +y, and a feature dead
    # ahead of the camera but off the travel direction drifts too). Fit it when both sides
    # are covered.
    s = np.sin(2.0 * (az_k - travel_az))
    per = daz_k
    inv_dist = 0.0  # forward step / distance of the features (their common parallax)
    nk = len(daz_k)
    if nk >= 8 and np.count_nonzero(s > 0.05) >= 3 and np.count_nonzero(s < -0.05) >= 3:
        # straight-line fit daz = c0 + c1 s (closed form: it runs every frame)
        sm = float(s.sum()) / nk
        dm = float(daz_k.sum()) / nk
        ds = s - sm
        c1 = float(ds @ (daz_k - dm)) / max(float(ds @ ds), 1e-12)
        coef = (dm - c1 * sm, c1)
        per = daz_k - coef[1] * s
        # the azimuth drifts by sin(az) step / D, i.e. sin(2 az) / (2 cos az) step / D
        inv_dist = 2.0 * float(coef[1])
    dh = float(median(per))
    spread = float(median(np.abs(per - dh))) * 1.4826 + 1e-5
    sigma = 1.2533 * spread / math.sqrt(len(per))
    # Pitch / roll jitter: common elevation change; roll shows as elevation change growing with
    # azimuth (rotation about the optical axis lifts one side and drops the other).
    del_ = (el1 - el0)[keep]
    caz = np.cos(az_k)
    if el_parallax is not None:
        del_ = del_ - np.asarray(el_parallax)[keep]
    elif inv_dist:
        # The same parallax lifts a feature above the horizon as it comes closer, by
        # sin(el) cos(el) cos(az) step / D: a per-frame bias of the pitch that has the sign of
        # the driving direction (and would scale every distance by a per cent or two).
        el_k = el0[keep]
        del_ = del_ - inv_dist * np.sin(el_k) * np.cos(el_k) * np.cos(az_k - travel_az)
    droll = sig_r = nan
    fit = None
    if len(az_k) >= 6 and float(az_k.max() - az_k.min()) > 0.1:
        a = np.stack([caz, -cos_tilt * np.sin(az_k)])  # (2, N): trimmed_lstsq wants it so
        fit = trimmed_lstsq(a.T, del_, min_keep=5)
    if fit is not None:
        coef_j, se_arr, _ = fit
        dpitch, droll = float(coef_j[0]), float(coef_j[1])
        sig_p, sig_r = float(se_arr[0]), float(se_arr[1])
    else:
        # pitch alone: the median lift, its standard error from the spread (with a few
        # features the caller floors it)
        lift = del_ / caz
        dpitch = float(median(lift))
        sig_p = 1.2533 * 1.4826 * float(median(np.abs(lift - dpitch))) / math.sqrt(len(lift))
    return SkyRotation(
        dh, per, sigma, dpitch, droll, int(len(per)), sig_p, sig_r, inv_dist if inv_dist else nan
    )


def epipolar_rotation(
    az0: np.ndarray,
    el0: np.ndarray,
    az1: np.ndarray,
    el1: np.ndarray,
    travel_az: float,
    min_features: int = 8,
) -> tuple[float, float] | None:
    """(change of heading, its standard error) of a camera that moved along level-frame
    azimuth `travel_az`, from features at any distance (None when too few or degenerate).

    A static point, the camera's two centres and the point's two rays lie in one plane: with
    n = t x r0 (t the direction of travel, r0 the first ray), the second ray turned into the
    first frame satisfies (R r1) . n = 0 whatever the point's distance. For a small rotation
    R = I + [w]x that is linear, w . (r1 x n) = -r1 . n, and the heading change is w's
    vertical part (pitch and roll come along as nuisances). Features near the direction of
    travel, and those on the horizon, whose parallax runs along the horizon, say little of
    the heading, and the fit weighs them so by itself; the distance of the others does not
    enter at all, unlike a learnt parallax, which lags a camera closing on a facade at a
    car's pace."""
    if len(az0) < min_features:
        return None
    ce0, ce1 = np.cos(el0), np.cos(el1)
    r0 = np.stack([np.sin(az0) * ce0, np.cos(az0) * ce0, np.sin(el0)], 1)
    r1 = np.stack([np.sin(az1) * ce1, np.cos(az1) * ce1, np.sin(el1)], 1)
    t = np.array([math.sin(travel_az), math.cos(travel_az), 0.0])
    n = np.cross(t, r0)
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 0.05  # not straight ahead of the travel (the focus of expansion)
    if np.count_nonzero(ok) < min_features:
        return None
    n = n[ok] / norm[ok, None]
    r1 = r1[ok]
    a = np.cross(r1, n)
    b = -np.einsum("ij,ij->i", r1, n)
    fit = trimmed_lstsq(a, b, min_keep=min_features)
    if fit is None:
        return None
    coef, se, _ = fit
    if not (math.isfinite(coef[2]) and math.isfinite(se[2])):
        return None
    return float(coef[2]), float(se[2])


# ============================================================================ fusion
class PoseFilter:
    """Complementary filter of heading and lateral position against absolute edge fixes."""

    def __init__(self, heading_gain: float = 0.2, lateral_gain: float = 0.2):
        self.heading_gain = heading_gain
        self.lateral_gain = lateral_gain

    def correction(
        self, heading_rad: float, x_m: float, fixes: list[EdgeFix], moving: bool
    ) -> tuple[float, float]:
        """(dheading, dx) to add to the predicted pose."""
        if not fixes:
            return 0.0, 0.0
        w = np.array([min(f.length_m, 10.0) / (1.0 + 20.0 * f.residual_m) for f in fixes])
        hs = np.array([f.heading_rad for f in fixes])
        xs = np.array([f.camera_x_m for f in fixes])
        h_meas = float((w * hs).sum() / w.sum())
        x_meas = float((w * xs).sum() / w.sum())
        q = min(1.0, float(w.sum()) / 4.0)
        dh = self.heading_gain * q * _wrap(h_meas - heading_rad)
        dx = self.lateral_gain * q * (x_meas - x_m) if moving else 0.0
        # never let one frame's correction be large
        lim = math.radians(0.2)
        dh = min(max(float(dh), -lim), lim)
        dx = min(max(float(dx), -0.02), 0.02)
        return dh, dx


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi
