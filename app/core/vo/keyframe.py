"""Keyframes: the along-road travel re-measured over several frames.

Frame-to-frame Lucas-Kanade is pulled towards zero motion by anything fixed to the image (the
sensor's pattern that is left, compression blocks): each step comes out a little short, and the
shortfall adds up (1-5 % on the simulator, worst at night). Tracking the same features from a
keyframe a few frames back, starting from where the frame-to-frame chain put them, the true
match is pixels away from "no motion", out of that pull's reach. The along-road part of the
difference corrects the pose (across the road the mat edges are the better reference).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.core.vo.features import (
    APERTURE_MIN_RATIO,
    REGION_GROUND,
    REGION_SKY,
    FeatureTracker,
    Preset,
    aperture_ratio,
)
from app.core.vo.geometry import ViewGeometry
from app.core.vo.jitter import JitterEstimator, JitterSnapshot
from app.core.vo.measure import SkyParallax
from app.core.vo.odometry import PoseIntegrator, ground_motion, solve_motion
from app.core.vo.planewarp import feature_box, inverse, match, rigid, warp_box
from app.core.vo.revisit import RevisitCorrector
from app.core.vo.robust import trimmed_lstsq
from app.core.vo.status import FrameStatus

KEYFRAME_STATUSES = (FrameStatus.OK, FrameStatus.STANDSTILL)  # a healthy feature set
MAX_KEY_FRAMES = 15  # frames between re-measurements at the latest (a second at 15 frames/s)
MIN_PAIRS = 10  # keyframe features needed for a re-measurement
# The re-tracked match may move this far from the chain's prediction: a fixed part for the
# match's own noise, and a share of the feature's travel since the keyframe for the chain's
# shortfall (1-5 %, see above), which grows with each feature's own motion. With a fixed
# 1.5 px, the matches of the near road, where that shortfall and the match's noise together
# reach 1.5 px, were cut off one-sidedly, and the ones kept leant towards the chain: the
# travel read 0.4-0.5 % short on freeway-day-a (0.2-0.3 % with the share).
MAX_REFINE_PX = 1.5
MAX_REFINE_SHARE = 0.08
MIN_SKY_LEVEL = 8  # sky features seen at the keyframe and now for their pitch change


@dataclass(frozen=True)
class Keyframe:
    """The image and the pose state a re-measurement starts from."""

    image: np.ndarray  # the tracking image (after the fixed-pattern filter)
    x: float
    y: float
    heading: float
    jitter: JitterSnapshot
    turned: float = 0.0  # the pose's measured rotation (`PoseIntegrator.turned`) here


class KeyframeCorrector:
    """Keeps a keyframe and corrects the pose's along-road position against it."""

    def __init__(
        self, geometry: ViewGeometry, axis_rad: float = 0.0, parallax: SkyParallax | None = None
    ):
        self.geometry = geometry
        # the roller's forward axis in the camera's ground frame (its direction of travel)
        self.axis_rad = float(axis_rad)
        # the sky features' distances (their rise between the keyframe and now)
        self.parallax = parallax
        self.key: Keyframe | None = None
        # the places of earlier passes (along-lane drift), set by the tracker
        self.revisits: RevisitCorrector | None = None
        # the camera's distance ahead of the axle it turns about (the motion model's swing)
        self.lever_m = 0.0
        self.frames = 0  # frames since the keyframe
        self.standing = 0  # ... of them snapped to a standstill (steady camera)
        self._last_status = ""

    def step(
        self,
        lk_img: np.ndarray,
        status: str,
        pose: PoseIntegrator,
        features: FeatureTracker,
        jitter: JitterEstimator,
        preset: Preset,
    ) -> None:
        """After the frame's motion is applied: re-measure when due, then maybe a new key."""
        key = self.key
        if status not in KEYFRAME_STATUSES or key is None:
            self._last_status = status
            self._set(lk_img, pose, features, jitter)
            return
        self.frames += 1
        # (not while vibrating: there a standing roller's re-measurements shake by
        # centimetres, and the vibration's smoothing, not the snap, carries a start)
        self.standing += int(status == FrameStatus.STANDSTILL and not jitter.active)
        moved = math.hypot(pose.x - key.x, pose.y - key.y)
        # also after a second of creeping: motion too slow for the frame-to-frame chain
        # (snapped to standstill) still shows against the keyframe
        travel = preset.keyframe_travel_m
        if features.ground_starved:
            travel = min(travel, preset.starved_keyframe_travel_m)
        # and at once when the roller stops: the last metres are settled before it stands,
        # rather than moving the standing roller a second later
        stopping = (
            status == FrameStatus.STANDSTILL
            and self._last_status != FrameStatus.STANDSTILL
            and moved > 0.02
        )
        self._last_status = status
        if moved < travel and self.frames < MAX_KEY_FRAMES and not stopping:
            return
        # the road has not moved in the image since before the keyframe (`settled`): the
        # roller stood all along, and a re-measurement could only add its own noise (at
        # 320x240 about a centimetre, which walked a standing roller at each reversal)
        still = status == FrameStatus.STANDSTILL and features.still_frames > self.frames
        corr = None if still else self.correction(lk_img, key, pose, features, jitter, preset)
        if corr is not None:
            pose.x += corr[0]
            pose.y += corr[1]
        rv = self.revisits
        if rv is not None:
            rv.odometer += moved
            # (not while vibrating: a place's view and today's are then at unknown levels)
            if not jitter.active and not still:
                rv.measure(lk_img, pose, features, jitter.current_homography())
            if moved >= 0.05:  # fed while moving only: a standing roller stays put
                fx, fy = rv.feed(moved)
                pose.x += fx
                pose.y += fy
        self._set(lk_img, pose, features, jitter)
        if rv is not None and status == FrameStatus.OK and not jitter.active:
            rv.lay(lk_img, pose, jitter.current_homography(), features.ground_row)

    def _set(
        self,
        lk_img: np.ndarray,
        pose: PoseIntegrator,
        features: FeatureTracker,
        jitter: JitterEstimator,
    ) -> None:
        features.set_keyframe()
        self.key = Keyframe(
            lk_img, pose.x, pose.y, pose.heading, jitter.snapshot(), turned=pose.turned
        )
        self.frames = 0
        self.standing = 0

    def _retrack(
        self,
        lk_img: np.ndarray,
        key: Keyframe,
        features: FeatureTracker,
        plane: tuple[np.ndarray, np.ndarray, float, np.ndarray],
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """Keyframe px and their re-tracked px now, of the ground features seen in both.

        `plane`: the key's and the current ground homographies and the chain's motion
        between them (g_key = R(dh) g_now + d). The view that saw the road from further away
        is warped onto the nearer one first (`_warp_onto`), then matched there."""
        ft = features
        sel = (ft.region == REGION_GROUND) & np.isfinite(ft.key_px[:, 0])
        if np.count_nonzero(sel) < MIN_PAIRS:
            return None
        pk = ft.key_px[sel].reshape(-1, 2).astype(np.float64)
        pc = ft.pts[sel].reshape(-1, 2).astype(np.float64)
        window = ft.lk_window
        h_key, h_now, dh, d = plane
        view = (-math.sin(self.geometry.pan_rad), math.cos(self.geometry.pan_rad))
        if float(d[0]) * view[0] + float(d[1]) * view[1] >= 0.0:
            # moved on: the key saw the road further away; its warp onto today's view
            warped = self._warp_onto(key.image, h_key, lk_img, h_now, dh, d, pk, pc, window)
            if warped is None:
                return None
            img, templ, origin = warped
            out = self._match(img, templ - origin, pc - origin, lk_img, window, origin)
            if out is None:
                return None
            pn, st = out
            pairs = (pk, pn)
        else:
            # backed off: today's view is the further one; warped onto the key's view,
            # today's features are found in the key image
            back = inverse(dh, d)
            warped = self._warp_onto(lk_img, h_now, key.image, h_key, *back, pc, pk, window)
            if warped is None:
                return None
            img, templ, origin = warped
            out = self._match(img, templ - origin, pk - origin, key.image, window, origin)
            if out is None:
                return None
            qk, st = out
            pairs = (qk, pc)
        return self._keep_close(pairs, st, pk, pc, lk_img, window)

    @staticmethod
    def _keep_close(
        pairs: tuple[np.ndarray, np.ndarray],
        status: np.ndarray,
        key_px: np.ndarray,
        chain_px: np.ndarray,
        lk_img: np.ndarray,
        window: int,
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """The re-tracked (key px, px now) pairs worth a re-measurement: found, near the
        chain's own match, and (while enough remain) not on a straight edge; None if fewer
        than MIN_PAIRS."""
        travel_px = np.hypot(*(chain_px - key_px).T)
        reach = MAX_REFINE_PX + MAX_REFINE_SHARE * travel_px
        # the re-tracked match near the chain's own (today's px against the chain's, or the
        # key px against the key feature's)
        moved = np.abs(pairs[1] - chain_px).max(axis=1) + np.abs(pairs[0] - key_px).max(axis=1)
        ok = (status == 1) & (moved < reach)
        if np.count_nonzero(ok) < MIN_PAIRS:
            return None
        # features on a straight edge (a kerb, a shadow line) cannot show motion along it:
        # they would keep the chain's along-road travel whatever it was (kept when too few
        # others remain, as on a dim night road)
        corner = ok & (aperture_ratio(lk_img, pairs[1], window) >= APERTURE_MIN_RATIO)
        if np.count_nonzero(corner) >= MIN_PAIRS:
            ok = corner
        return pairs[0][ok], pairs[1][ok]

    @staticmethod
    def _match(
        template_img: np.ndarray,
        template_px: np.ndarray,
        start_px: np.ndarray,
        target_img: np.ndarray,
        window: int,
        origin: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """Lucas-Kanade from `template_img` (at `template_px`, in its own coordinates) into
        `target_img` (full size; its box at `origin` when the template is a box, else the
        whole image), starting at `start_px` (box coordinates), both high-passed: (found px
        in the target's full coordinates, status)."""
        if origin is None:
            origin = np.zeros(2)  # the whole images
        bh, bw = template_img.shape[:2]
        x0, y0 = int(origin[0]), int(origin[1])
        target = target_img[y0 : y0 + bh, x0 : x0 + bw]
        if target.shape[:2] != (bh, bw) or bw < window or bh < window:
            return None
        found, st = match(template_img, target, template_px, start_px, window)
        return found + origin, st

    def _warp_onto(
        self,
        src_img: np.ndarray,
        h_src: np.ndarray,
        dst_img: np.ndarray,
        h_dst: np.ndarray,
        dh: float,
        d: np.ndarray,
        src_px: np.ndarray,
        dst_px: np.ndarray,
        window: int,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """(`src_img` warped by the road plane onto the other view, over the box around
        `dst_px` there; `src_px` carried into that view; the box's origin), for the motion
        g_src = R(dh) g_dst + d between the two views' ground frames.

        Over a keyframe's 0.3-0.6 m a road patch grows or shrinks by several per cent, more
        at its near edge than at its far one, and it moves through the lens's vignetting and
        the gain's drift: matched as they were, the re-tracked travel read 0.8 % short
        forward and 1.2 % reversing (freeway-day-a, seed 1, against the true projection).
        Warped by the plane's motion as the chain measured it, a patch is only the chain's
        shortfall (tenths of a pixel) away and keeps its shape; without their local means
        the brightness changes fall out too (0.2 % and 0.4 %). The warp always magnifies: the
        view from further away is warped onto the nearer one (shrunk by a bilinear warp, the
        near view's fine texture is not the far view's: reversing, that read 0.7 % short)."""
        geo = self.geometry
        box = feature_box(dst_px, dst_img.shape[1], dst_img.shape[0], window)
        if box is None:
            return None
        warped = warp_box(geo, src_img, h_src, h_dst, dh, d, box)
        if warped is None:
            return None  # the box reaches past the horizon
        # the source features' place in the warp: their ground points carried over
        g_src = geo.to_ground(geo.undistort(src_px), h_src)
        carried = geo.camera.distort_points(geo.to_image(rigid(g_src, *inverse(dh, d)), h_dst))
        if not np.all(np.isfinite(carried)):
            return None
        return warped, carried, np.array(box[:2], np.float64)

    def sky_level_change(
        self, key: Keyframe, pose: PoseIntegrator, features: FeatureTracker
    ) -> tuple[float, float] | None:
        """The camera's pitch and roll change from the keyframe to now, from the sky features
        seen in both (None with too few).

        While the camera vibrates, the keyframe's level is otherwise the sum of the frames'
        measured changes since, whose errors add up frame by frame (7e-4 rad over eight
        frames of 0.3-degree vibration), and a pitch error maps the re-measured travel
        (a centimetre or two per keyframe, the same as the chain it corrects). The distant
        features show the change between the two frames at once, to a fraction of a pixel
        over their number; their rise as the camera came closer (their learnt distances) is
        taken off first."""
        sel = (features.region == REGION_SKY) & np.isfinite(features.key_px[:, 0])
        if np.count_nonzero(sel) < MIN_SKY_LEVEL:
            return None
        geo = self.geometry
        az0, el0 = geo.azimuth_elevation(geo.undistort(features.key_px[sel].astype(np.float64)))
        az1, el1 = geo.azimuth_elevation(geo.undistort(features.pts[sel].astype(np.float64)))
        d_el = el1 - el0
        if self.parallax is not None:
            par = self.parallax
            h = pose.heading + self.axis_rad
            forward = -(pose.x - key.x) * math.sin(h) + (pose.y - key.y) * math.cos(h)
            inv_d = par.inverse_distances(features, np.flatnonzero(sel))
            d_el = d_el - forward * inv_d * np.sin(el0) * np.cos(el0) * np.cos(az0 - par.travel_az)
        if float(az0.max() - az0.min()) < 0.1:
            return None
        a = np.column_stack([np.cos(az0), -geo.cos_tilt * np.sin(az0)])
        fit = trimmed_lstsq(a, d_el, min_keep=MIN_SKY_LEVEL - 2)
        if fit is None:
            return None
        coef, _, _ = fit
        if not (math.isfinite(coef[0]) and math.isfinite(coef[1])):
            return None
        return float(coef[0]), float(coef[1])

    def correction(
        self,
        lk_img: np.ndarray,
        key: Keyframe,
        pose: PoseIntegrator,
        features: FeatureTracker,
        jitter: JitterEstimator,
        preset: Preset,
    ) -> tuple[float, float] | None:
        """The (dx, dy) that moves the pose to the keyframe's measurement along the road, or
        None when the re-measurement is not trustworthy."""
        geo = self.geometry
        # the keyframe seen at today's jitter level minus the changes measured since
        key_pitch, key_roll = jitter.level_at(key.jitter)
        if jitter.active:
            sky = self.sky_level_change(key, pose, features)
            if sky is not None:
                key_pitch, key_roll = jitter.pitch - sky[0], jitter.roll - sky[1]
        h_key = geo.jitter_homography(key_pitch, key_roll)
        h_now = jitter.current_homography()
        # the images' rotation since the keyframe: the frames' measured turns, not the
        # heading's change, which also holds the mat edges' absolute nudges. A nudge is no
        # rotation between the two images; taken as one, the fit explained it by moving the
        # road along (by the features' mean lateral offset times the nudge)
        dh_chain = pose.turned - key.turned
        # the chain's shift since the key, in the key's camera frame
        ck, sk = math.cos(key.heading), math.sin(key.heading)
        wx, wy = pose.x - key.x, pose.y - key.y
        d_chain = np.array([ck * wx + sk * wy, -sk * wx + ck * wy])
        pairs = self._retrack(lk_img, key, features, (h_key, h_now, dh_chain, d_chain))
        if pairs is None:
            return None
        g0 = geo.to_ground(geo.undistort(pairs[0]), h_key)
        g1 = geo.to_ground(geo.undistort(pairs[1]), h_now)
        fin = np.all(np.isfinite(g0), 1) & np.all(np.isfinite(g1), 1)
        g0, g1 = g0[fin], g1[fin]
        if len(g0) < MIN_PAIRS:
            return None
        r2 = np.maximum((g1 * g1).sum(1), 0.01) + geo.height_m**2
        scale = r2 / (geo.fy * geo.height_m)
        m = ground_motion(g0, g1, scale, dh_chain)
        if not math.isfinite(m.dheading_rad) or m.n_inliers < 8:
            return None
        sig_px = preset.lk_sigma_px
        inl = m.inliers
        joint = solve_motion(
            g0[inl],
            g1[inl],
            np.sqrt(r2[inl]) / geo.fx * sig_px,
            scale[inl] * sig_px,
            (dh_chain, m.shift_m),
            (dh_chain, math.radians(0.05)),
            preset.slip_sigma_m * max(self.frames, 1),
            axis_rad=self.axis_rad,
            lever_m=self.lever_m,
        )
        c, s = math.cos(key.heading), math.sin(key.heading)
        d = joint.shift_m
        end_x = key.x + c * d[0] - s * d[1]
        end_y = key.y + s * d[0] + c * d[1]
        ex, ey = end_x - pose.x, end_y - pose.y
        # along the direction of travel only (the roller's axis, not the camera's +y)
        hx, hy = -math.sin(pose.heading + self.axis_rad), math.cos(pose.heading + self.axis_rad)
        along = ex * hx + ey * hy
        travel = math.hypot(d[0], d[1])
        # implausible beyond a tenth of the travel (keep the chain), and what the frames
        # snapped to a standstill since the key hid: a slow start's first centimetres, which
        # the chain counted as none (their share of the frames bounds their share of it)
        snapped = self.standing / max(self.frames, 1)
        if abs(along) > (0.1 + snapped) * travel + 0.03:
            return None
        chain = math.hypot(pose.x - key.x, pose.y - key.y)
        if chain < 0.05 and abs(along) < 0.01:
            return None  # standing: the keyframe sees only its own noise
        return along * hx, along * hy
