"""Revisits: the position along the lane re-measured where an earlier pass went.

Across the lane the mat edges hold the position; along it nothing does. The keyframes keep the
along-road travel within tenths of a per cent, but forward and reversing travel read a little
differently, and a difference that is the same at each reversal accumulates: on the
simulator's freeway-night, 1.5 m after nine reversals. A roller, though, goes over the same
road again and again. So the view of the road is kept as a *place* (the tracking image below
the ground row, with its pose and homography) about every metre of a pass, and when the pose
later comes back within reach of a place, after enough travel that this is another pass, the
current view is matched against it:

1. the place's image is warped onto today's view by the poses' difference (`planewarp`), so a
   road patch is only the drift since then away and keeps its shape;
2. today's ground features are found in it by Lucas-Kanade on the high-passed images;
3. a robust rigid fit of the ground points gives where the camera stands against the place.

The difference between that and the pose, along the direction of travel, is the drift since
the place was laid. It is fed back a few centimetres at each keyframe, so the pass map sees no
jump. The first pass over a road sets its places; the later passes agree with them, and the
position along the lane keeps the first pass's error instead of adding one at each reversal.
(Across, the mat edges stay the reference: the places are not used there.)

Nothing here is special to a simulator: a place is matched only when the robust fit of enough
ground points agrees with the pose's heading; a place that no longer looks the same (a rolled
mat cooling, a vehicle parked on it) gives no fit and is skipped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.core.vo.features import APERTURE_MIN_RATIO, REGION_GROUND, aperture_ratio
from app.core.vo.geometry import ViewGeometry
from app.core.vo.odometry import ground_motion
from app.core.vo.planewarp import feature_box, match, match_in_box, rigid, warp_box

PLACE_SPACING_M = 1.0  # a new place when none is within half of this
MIN_TRAVEL_SINCE_M = 4.0  # odometer travel since a place was laid before it is revisited
REACH_ALONG_M = 0.5  # a place is matched when the pose is this close along ...
REACH_ACROSS_M = 2.5  # ... and across the direction of travel (the next strip)
REACH_HEADING_DEG = 4.0  # ... and the heading this close
MIN_PAIRS = 12  # ground features in both views for a match
MIN_INLIERS = 10  # ... that the rigid fit keeps
MIN_INLIER_SHARE = 0.5  # ... and at least this share of them (the road is one rigid plane)
MAX_ROUND_TRIP_PX = 0.3  # a match tracked back lands this close to where it started
MAX_HEADING_DIFF_DEG = 0.5  # fit's rotation against the poses' difference
MATCH_LEVELS = 2  # pyramid levels of the match (the first revisit may be decimetres off)
MAX_MATCH_PX = 12.0  # the match may move this far from the pose's prediction
MAX_DRIFT_SHARE = 0.01  # a correction beyond 1 % of the travel since the place is implausible
MAX_CORRECTION_M = 2.0
MATCH_GAIN = 0.2  # share of a match's difference taken into the pending correction
MEMORY_BYTES = 200_000_000  # the places' images at most (then no new places are laid)
FEED_M = 0.01  # correction fed back at each keyframe: this much ...
FEED_SHARE = 0.05  # ... plus this share of the keyframe's travel


@dataclass(frozen=True)
class Place:
    """A view of the road kept for later passes."""

    image: np.ndarray  # tracking image rows from `row0` down
    row0: int
    x: float
    y: float
    heading: float
    homography: np.ndarray  # ground homography of the view (its jitter level)
    odometer: float  # travel (m) when it was laid


@dataclass
class RevisitStats:
    """What the revisits did over a run."""

    places: int = 0
    matches: int = 0  # places matched
    rejected: int = 0  # matches the checks refused
    fed_m: float = 0.0  # along-lane correction fed into the pose in all (m, absolute)


class RevisitCorrector:
    """Keeps places and corrects the pose's along-lane position against them."""

    def __init__(self, geometry: ViewGeometry, axis_rad: float = 0.0):
        self.geometry = geometry
        self.axis_rad = float(axis_rad)
        self.places: list[Place] = []
        # x, y, heading and odometer of the places (for the nearest search)
        self._xy = np.zeros((0, 4))
        self._bytes = 0
        self.odometer = 0.0
        self.pending = 0.0  # along-lane correction still to feed (m)
        self._pending_dir = (0.0, 1.0)  # ... along this world direction
        self.stats = RevisitStats()

    # ------------------------------------------------------------------ places
    def lay(self, lk_img: np.ndarray, pose, homography: np.ndarray, ground_row: int) -> bool:
        """Keep the view as a place unless one is near already (or the memory is full)."""
        if len(self.places):
            d = np.hypot(self._xy[:, 0] - pose.x, self._xy[:, 1] - pose.y)
            if float(d.min()) < 0.5 * PLACE_SPACING_M:
                return False
        row0 = int(np.clip(ground_row, 0, lk_img.shape[0] - 1))
        roi = np.ascontiguousarray(lk_img[row0:])
        if self._bytes + roi.nbytes > MEMORY_BYTES:
            return False
        place = Place(roi, row0, pose.x, pose.y, pose.heading, homography.copy(), self.odometer)
        self.places.append(place)
        self._xy = np.vstack([self._xy, [pose.x, pose.y, pose.heading, self.odometer]])
        self._bytes += roi.nbytes
        self.stats.places = len(self.places)
        return True

    def _nearest(self, pose) -> Place | None:
        if not len(self.places):
            return None
        h = pose.heading + self.axis_rad
        dx, dy = self._xy[:, 0] - pose.x, self._xy[:, 1] - pose.y
        along = -dx * math.sin(h) + dy * math.cos(h)
        across = dx * math.cos(h) + dy * math.sin(h)
        dh = np.degrees(np.abs((self._xy[:, 2] - pose.heading + math.pi) % (2 * math.pi) - math.pi))
        old = self.odometer - self._xy[:, 3] >= MIN_TRAVEL_SINCE_M
        ok = (
            old
            & (np.abs(along) <= REACH_ALONG_M)
            & (np.abs(across) <= REACH_ACROSS_M)
            & (dh <= REACH_HEADING_DEG)
        )
        if not np.any(ok):
            return None
        cost = np.where(ok, np.abs(along) + 0.2 * np.abs(across), np.inf)
        return self.places[int(np.argmin(cost))]

    # ------------------------------------------------------------------ matching
    def measure(self, lk_img: np.ndarray, pose, features, homography: np.ndarray) -> float | None:
        """The along-lane difference (m) between where the nearest old place puts the camera
        and the pose, or None (no place in reach, or no trustworthy match)."""
        place = self._nearest(pose)
        if place is None:
            return None
        geo = self.geometry
        ft = features
        sel = (ft.region == REGION_GROUND) & np.all(np.isfinite(ft.pts), axis=1)
        if np.count_nonzero(sel) < MIN_PAIRS:
            return None
        pts = ft.pts[sel].astype(np.float64)
        height, width = lk_img.shape[:2]
        window = ft.lk_window
        # the poses' difference: g_place = R(dh) g_now + d
        dh = pose.heading - place.heading
        c, s = math.cos(place.heading), math.sin(place.heading)
        wx, wy = pose.x - place.x, pose.y - place.y
        d = np.array([c * wx + s * wy, -s * wx + c * wy])
        g_now = geo.to_ground(geo.undistort(pts), homography)
        ok = np.all(np.isfinite(g_now), axis=1)
        # where the features were in the place's view: inside what it kept
        src = geo.camera.distort_points(geo.to_image(rigid(g_now[ok], dh, d), place.homography))
        inside = np.zeros(len(pts), bool)
        half = window // 2 + 1
        inside[np.flatnonzero(ok)] = (
            np.all(np.isfinite(src), axis=1)
            & (src[:, 0] >= half)
            & (src[:, 0] < width - half)
            & (src[:, 1] >= place.row0 + half)
            & (src[:, 1] < height - half)
        )
        if np.count_nonzero(inside) < MIN_PAIRS:
            return None
        pts, g_now = pts[inside], g_now[inside]
        box = feature_box(pts, width, height, window)
        if box is None:
            return None
        box = (box[0], max(box[1], ft.ground_row), box[2], box[3])
        if box[3] - box[1] < window:
            return None
        warped = warp_box(geo, place.image, place.homography, homography, dh, d, box, place.row0)
        if warped is None:
            return None
        found, st = match_in_box(lk_img, warped, box, pts, window, MATCH_LEVELS)
        # and back: a true match returns to where it started, one that locked onto look-alike
        # texture (a view of other road) mostly does not
        origin = np.array(box[:2], np.float64)
        templ = lk_img[box[1] : box[3], box[0] : box[2]]
        back, st_b = match(warped, templ, found - origin, pts - origin, window, MATCH_LEVELS)
        round_trip = np.hypot(*(back + origin - pts).T)
        good = (
            (st == 1)
            & (st_b == 1)
            & (round_trip < MAX_ROUND_TRIP_PX)
            & (np.abs(found - pts).max(axis=1) < MAX_MATCH_PX)
        )
        # straight edges (the mat's, lane lines) cannot show the motion along them (kept
        # when too few others remain, as on a dim night road: they hold the prediction)
        corner = good & (aperture_ratio(lk_img, pts, window) >= APERTURE_MIN_RATIO)
        if np.count_nonzero(corner) >= MIN_PAIRS:
            good = corner
        if np.count_nonzero(good) < MIN_PAIRS:
            self.stats.rejected += 1
            return None
        g_now = g_now[good]
        g_place = rigid(geo.to_ground(geo.undistort(found[good]), homography), dh, d)
        r2 = np.maximum((g_now * g_now).sum(1), 0.01) + geo.height_m**2
        scale = r2 / (geo.fy * geo.height_m)
        fit = ground_motion(g_place, g_now, scale, dh)
        if (
            not math.isfinite(fit.dheading_rad)
            or fit.n_inliers < max(MIN_INLIERS, MIN_INLIER_SHARE * len(g_now))
            or abs(math.degrees(fit.dheading_rad - dh)) > MAX_HEADING_DIFF_DEG
        ):
            self.stats.rejected += 1
            return None
        # the camera (the origin of today's ground frame) in the world, as the place sees it
        mx = place.x + c * fit.shift_m[0] - s * fit.shift_m[1]
        my = place.y + s * fit.shift_m[0] + c * fit.shift_m[1]
        h = pose.heading + self.axis_rad
        along = -(mx - pose.x) * math.sin(h) + (my - pose.y) * math.cos(h)
        bound = min(MAX_CORRECTION_M, 0.05 + MAX_DRIFT_SHARE * (self.odometer - place.odometer))
        if not math.isfinite(along) or abs(along) > bound:
            self.stats.rejected += 1
            return None
        self.stats.matches += 1
        # each match holds its place's own error (the pose's along-lane error when the place
        # was laid: centimetres from one place to the next), so the drift is the average
        # over several places (what is fed meanwhile comes off the next matches too)
        self.pending += MATCH_GAIN * (along - self.pending)
        self._pending_dir = (-math.sin(h), math.cos(h))
        return along

    def feed(self, travel_m: float) -> tuple[float, float]:
        """The part of the pending correction to apply now (world dx, dy): a centimetre and a
        twentieth of the keyframe's travel at most, so the pose never jumps."""
        step = FEED_M + FEED_SHARE * max(travel_m, 0.0)
        take = max(-step, min(step, self.pending))
        self.pending -= take
        self.stats.fed_m += abs(take)
        return take * self._pending_dir[0], take * self._pending_dir[1]
