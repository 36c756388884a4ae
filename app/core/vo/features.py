"""Corner features of the roller camera: detection per region, tracking, maturity.

The frame is split by two rows into the sky (distant features, used for rotation), a dead zone
around the horizon (ignored) and the ground (translation). Harris corners
(`cv2.goodFeaturesToTrack` with the Harris measure, dissertation ch. 2/3) are found per region in
a coarse grid of cells, each with its share of the region's budget, so that features stay spread
out instead of piling up on the most textured patch. Each frame the set is only topped up where
it has gaps: a mask blanks a disc around every live feature.

Tracking is pyramidal Lucas-Kanade (`cv2.calcOpticalFlowPyrLK`) with a forward-backward check:
a feature survives when tracking it back lands within `fb_threshold_px` of where it started.
Features that drift into the dead zone, leave the image or change region are dropped.

Maturity follows the dissertation: red when new, yellow after 3 tracked frames, green after 5.
Only green features are used for motion.

The presets (`presets`: the dissertation's table 4 plus tuning extras) set the budgets and
the detector's parameters.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from app.core.vo.presets import PRESETS, Preset, PresetName  # noqa: F401 - importable here too

REGION_SKY = 0
REGION_GROUND = 1
MATURITY_RED = 0
MATURITY_YELLOW = 1
MATURITY_GREEN = 2
YELLOW_AGE = 3
GREEN_AGE = 5


@dataclass
class TrackStep:
    """Feature pairs of one tracking step (all arrays aligned)."""

    prev_px: np.ndarray  # (N,2) float32 raw px in the previous frame
    cur_px: np.ndarray  # (N,2) float32 raw px in this frame
    age: np.ndarray  # (N,) int32 tracked frames (after this step)
    region: np.ndarray  # (N,) uint8
    lk_error: np.ndarray | None = None  # (N,) mean absolute patch difference of the track
    # undistorted px of prev_px / cur_px (float64), when the tracker has an `undistort`
    prev_und: np.ndarray | None = None
    cur_und: np.ndarray | None = None


# `FeatureTracker.settled`: the median ground feature within this of its place (px) ...
SETTLED_PX = 0.15
SETTLED_FRAMES = 4  # ... for this many frames
CREEP_PX_PER_FRAME = 0.02  # a settled image drifting slower than this stays settled
CREEP_WINDOW = 8  # ... over this many frames
MIN_ANCHORED = 8  # ground features that have a place to compare with


def maturity_of(age: np.ndarray) -> np.ndarray:
    """0 red, 1 yellow, 2 green from the number of tracked frames."""
    return (age >= YELLOW_AGE).astype(np.uint8) + (age >= GREEN_AGE).astype(np.uint8)


class FeatureTracker:
    """Keeps the live feature set of one video: detect, track, age, drop."""

    def __init__(
        self,
        width: int,
        height: int,
        sky_row: int,
        ground_row: int,
        preset: Preset,
        undistort: Callable[[np.ndarray], np.ndarray] | None = None,
    ):
        self.width = int(width)
        self.height = int(height)
        self.sky_row = int(np.clip(sky_row, 0, height))
        self.ground_row = int(np.clip(max(ground_row, self.sky_row), 0, height))
        self.preset = preset
        self.quality_scale = 1.0  # set by the tracker's auto mode
        self.contrast_scale = 1.0  # of the ground's min_contrast, set by the tracker
        self.pts = np.zeros((0, 2), np.float32)
        # Each point's undistorted position, kept with it: a feature's position of this frame
        # is the previous one of the next, so each frame undistorts only the tracked and the
        # new points once (float64; empty without `undistort`).
        self.undistort = undistort
        self.und = np.zeros((0, 2))
        self.age = np.zeros(0, np.int32)
        self.region = np.zeros(0, np.uint8)
        self.key_px = np.zeros((0, 2), np.float32)  # position in the keyframe (NaN: born later)
        # position when the image last moved (NaN: born since), for `settled`
        self.anchor_px = np.zeros((0, 2), np.float32)
        self._anchor_age = 0
        self._still_run = 0  # frames settled in a row
        self._creep_grace = False  # re-anchored on a creep: settled while the anchor is young
        self._disp_hist: list[np.ndarray] = []  # the last frames' common displacements (px)
        # per feature: sums for its parallax (inverse distance) fit, kept by the tracker
        self.parallax = np.zeros((0, 2), np.float64)
        # per feature: sums of its lift fit (how far off the road plane, `vo.lift`): sums of
        # weighted readings, of weights and of weighted squares, and the number of readings
        self.lift = np.zeros((0, 4), np.float64)
        self._prev_pyr: np.ndarray | None = None
        self._sky_supply: int | None = (
            None  # corners the sky gave at the last detection (None = unknown)
        )
        # most ground cells needed the small Harris block at the last detection (weak texture)
        self.ground_starved = False
        self._cells = self._make_cells()
        self._cell_lut: np.ndarray | None = None
        self._frame = -1
        # 0 where no corner should be sought (set by the tracker: along the mat edges, whose
        # corners only slide along the edge and outshine the road's texture in a cell)
        self.exclude_mask: np.ndarray | None = None
        self._after_detect = 0

    # ------------------------------------------------------------------ setup
    @property
    def lk_window(self) -> int:
        if self.preset.lk_window > 0:
            return int(self.preset.lk_window) | 1
        return int(9 * max(1.0, (self.width / 320.0) ** 0.5)) | 1

    @property
    def lk_levels(self) -> int:
        if self.preset.lk_levels > 0:
            return int(self.preset.lk_levels)
        return 2 + int(round(np.log2(max(1.0, self.width / 320.0))))

    def set_preset(self, preset: Preset) -> None:
        self.preset = preset
        self._cells = self._make_cells()
        self._cell_lut = None

    def _make_cells(self) -> list[tuple[int, int, int, int, int, int]]:
        """Grid cells (region, x0, y0, x1, y1, index) over sky and ground."""
        p = self.preset
        cells: list[tuple[int, int, int, int, int, int]] = []
        for region, y0, y1, rows in (
            (REGION_SKY, 0, self.sky_row, p.grid_rows_sky),
            (REGION_GROUND, self.ground_row, self.height, p.grid_rows_ground),
        ):
            if y1 - y0 < 8:
                continue
            ys = np.linspace(y0, y1, rows + 1).round().astype(int)
            xs = np.linspace(0, self.width, p.grid_cols + 1).round().astype(int)
            for r in range(rows):
                for c in range(p.grid_cols):
                    cells.append((region, xs[c], ys[r], xs[c + 1], ys[r + 1], len(cells)))
        return cells

    def reset(self) -> None:
        """Forget all features (after a bad frame)."""
        self.key_px = np.zeros((0, 2), np.float32)
        self.anchor_px = np.zeros((0, 2), np.float32)
        self._anchor_age = 0
        self._still_run = 0
        self._creep_grace = False
        self._disp_hist = []
        self.parallax = np.zeros((0, 2), np.float64)
        self.lift = np.zeros((0, 4), np.float64)
        self.pts = np.zeros((0, 2), np.float32)
        self.und = np.zeros((0, 2))
        self.age = np.zeros(0, np.int32)
        self.region = np.zeros(0, np.uint8)
        self._prev_pyr = None

    def budgets(self) -> tuple[int, int]:
        """(sky, ground) corner budgets; an empty sky hands its share to the ground."""
        p = self.preset
        if self.sky_row < 8:
            return 0, p.max_corners
        sky = int(round(p.max_corners * p.sky_share))
        if self._sky_supply is not None and self._sky_supply < sky:
            # Keep probing the sky with a few corners; the rest goes to the ground.
            sky = max(min(sky, 4), min(sky, self._sky_supply + 4))
        return sky, p.max_corners - sky

    # ------------------------------------------------------------------ per frame
    def step(
        self,
        grey: np.ndarray,
        predict: Callable[[np.ndarray, np.ndarray], np.ndarray | None] | None = None,
        max_level: int | None = None,
    ) -> TrackStep:
        """Track the live features into `grey`, then top up; returns the tracked pairs.

        `predict(undistorted px, region)` gives each feature's expected flow (px, from the
        last motion): Lucas-Kanade then starts there, so fast motion is found within the
        window instead of relying on the pyramid alone. `max_level` overrides
        the pyramid depth (for a large expected shift without a prediction)."""
        pyr = grey  # (the Python binding cannot take a pre-built pyramid)
        step = TrackStep(
            np.zeros((0, 2), np.float32),
            np.zeros((0, 2), np.float32),
            np.zeros(0, np.int32),
            np.zeros(0, np.uint8),
            prev_und=np.zeros((0, 2)),
            cur_und=np.zeros((0, 2)),
        )
        if self._prev_pyr is not None and len(self.pts):
            p1, ok, err1 = self._track(pyr, predict, max_level)
            # A window that sticks out of the image sees the border (static): drop the feature.
            u, v = p1[:, 0], p1[:, 1]
            m = self.lk_window // 2 + 1
            ok &= (u >= m) & (u <= self.width - 1 - m) & (v >= m) & (v <= self.height - 1 - m)
            in_sky = v < self.sky_row
            in_ground = v >= self.ground_row
            ok &= np.where(self.region == REGION_SKY, in_sky, in_ground)
            step = TrackStep(
                self.pts[ok],
                p1[ok].astype(np.float32),
                self.age[ok] + 1,
                self.region[ok],
                err1.ravel()[ok].astype(np.float32),
            )
            if self.undistort is not None:
                step.prev_und = self.und[ok]
                step.cur_und = self.undistort(step.cur_px)
                self.und = step.cur_und
            self.pts, self.age, self.region = step.cur_px, step.age, step.region
            self.key_px = self.key_px[ok]
            self.anchor_px = self.anchor_px[ok]
            self.parallax = self.parallax[ok]
            self.lift = self.lift[ok]
        self._prev_pyr = pyr
        # Topping up every few frames is enough (a feature lives for tens of frames); sooner
        # when the set has thinned out, e.g. after a bad frame.
        self._frame += 1
        if (
            self._frame % max(1, self.preset.detect_every) == 0
            or len(self.pts) < 0.7 * self._after_detect
        ):
            self._detect(grey)
            self._after_detect = len(self.pts)
        return step

    def _track(
        self,
        pyr: np.ndarray,
        predict: Callable[[np.ndarray, np.ndarray], np.ndarray | None] | None,
        max_level: int | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """LK of the live features from the previous image into `pyr` with the
        forward-backward check: (new px (N,2), ok mask, LK errors)."""
        assert self._prev_pyr is not None
        prev = self._prev_pyr
        flow = predict(self.und, self.region) if predict is not None and len(self.und) else None
        levels = self.lk_levels if max_level is None else int(max_level)
        guess = None
        if flow is not None and len(flow) == len(self.pts):
            guess = (self.pts + flow).astype(np.float32)
        ground_h = getattr(predict, "ground_h", None) if guess is not None else None
        gnd = self.region == REGION_GROUND
        if ground_h is None or not np.any(gnd):
            return self._lk(prev, pyr, self.pts, guess, levels)
        # The road seen from a metre closer is a magnified, sheared copy of the last frame's
        # (a patch 7 m ahead grows by a sixth), and a translation-only Lucas-Kanade window
        # settles short of the true shift on it (city-car: ground corners read 2-5 % short,
        # lane-line sides 10-30 %). So the ground features are tracked from the previous
        # image warped by the road plane's predicted motion: the patches match up to the
        # prediction's error, and each feature's match is still exact, because the warped
        # image at H p0 shows what the previous one showed at p0.
        h = np.asarray(ground_h, np.float64)
        warped = cv2.warpPerspective(
            prev,
            h,
            (self.width, self.height),
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REPLICATE,
        )
        pg = self.pts[gnd].astype(np.float64)
        start = pg @ h[:, :2].T + h[:, 2]
        start = (start[:, :2] / start[:, 2:3]).astype(np.float32)
        p1 = np.zeros_like(self.pts)
        ok = np.zeros(len(self.pts), bool)
        err = np.zeros(len(self.pts), np.float32)
        fin = np.all(np.isfinite(start), axis=1)
        gi = np.flatnonzero(gnd)
        if np.any(fin):
            a, b = _local_contrast(warped), _local_contrast(pyr)
            p1g, okg, errg = self._lk(a, b, start[fin], start[fin], self.lk_levels)
            p1[gi[fin]], ok[gi[fin]], err[gi[fin]] = p1g, okg, errg
        si = np.flatnonzero(~gnd)
        if len(si):
            assert guess is not None  # (a plane's map comes with a prediction)
            p1s, oks, errs = self._lk(prev, pyr, self.pts[si], guess[si], levels)
            p1[si], ok[si], err[si] = p1s, oks, errs
        return p1, ok, err

    def _lk(
        self,
        prev: np.ndarray,
        cur: np.ndarray,
        pts: np.ndarray,
        guess: np.ndarray | None,
        levels: int,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pyramidal LK of `pts` from `prev` into `cur` (starting at `guess` when given) with
        the forward-backward check: (new px (N,2), ok mask, LK errors (N,))."""
        p0 = np.ascontiguousarray(pts, np.float32).reshape(-1, 1, 2)
        win = (self.lk_window, self.lk_window)
        crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.002)
        if guess is not None:
            p1, st1, err1 = cv2.calcOpticalFlowPyrLK(
                prev,
                cur,
                p0,
                np.ascontiguousarray(guess, np.float32).reshape(-1, 1, 2),
                winSize=win,
                maxLevel=levels,
                criteria=crit,
                flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
            )
        else:
            p1, st1, err1 = cv2.calcOpticalFlowPyrLK(
                prev, cur, p0, None, winSize=win, maxLevel=levels, criteria=crit
            )
        # Backward check started at the original position: cheap (the base level only)
        # and it still fails when the patch at p1 does not match the one at p0.
        p0b, st2, _ = cv2.calcOpticalFlowPyrLK(
            cur,
            prev,
            p1,
            p0.copy(),
            winSize=win,
            maxLevel=0,
            criteria=crit,
            flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
        )
        p1 = p1.reshape(-1, 2)
        fb = np.abs(p0b.reshape(-1, 2) - p0.reshape(-1, 2)).max(axis=1)
        ok = (st1.ravel() == 1) & (st2.ravel() == 1) & (fb < self.preset.fb_threshold_px)
        return p1, ok, err1.ravel()

    def _detect(self, grey: np.ndarray) -> None:
        """Top up each grid cell that has fewer corners than its budget."""
        p = self.preset
        _, ground_budget = self.budgets()
        todo = self._cells_to_top_up()
        if not todo:
            return
        mask = cv2.bitwise_and(self._gap_mask(), self._texture_mask(grey))
        if self.exclude_mask is not None and self.exclude_mask.shape == mask.shape:
            mask = cv2.bitwise_and(mask, self.exclude_mask)
        new_pts, new_region = [], []
        sky_found = 0
        ground_tried = ground_small = 0
        sky_tried = False
        quality = min(max(float(p.quality_level * self.quality_scale), 1e-5), 0.5)
        for (region, x0, y0, x1, y1, _), n in todo:
            found, retried = self._cell_corners(
                grey[y0:y1, x0:x1], mask[y0:y1, x0:x1], region, n, quality
            )
            if region == REGION_SKY:
                sky_tried = True
            else:
                ground_tried += 1
            ground_small += int(retried)
            if found is None:
                continue
            found = found.reshape(-1, 2)
            found += (x0, y0)
            new_pts.append(found)
            new_region.append(np.full(len(found), region, np.uint8))
            if region == REGION_SKY:
                sky_found += len(found)
        if ground_tried >= 2:
            n_ground = int(np.count_nonzero(self.region == REGION_GROUND))
            n_ground += sum(len(f) for f, r in zip(new_pts, new_region) if r[0] == REGION_GROUND)
            self.ground_starved = (
                2 * ground_small > ground_tried and n_ground < 0.35 * ground_budget
            )
        if sky_tried:
            n_sky_live = int(np.count_nonzero(self.region == REGION_SKY))
            self._sky_supply = n_sky_live + sky_found
        if new_pts:
            self._append(np.concatenate(new_pts).astype(np.float32), np.concatenate(new_region))

    def _cells_to_top_up(self) -> list[tuple[tuple[int, int, int, int, int, int], int]]:
        """(cell, corners wanted) of the cells that have lost a real share of their budget
        (topping up only those saves detector calls)."""
        sky_budget, ground_budget = self.budgets()
        n_cells = {REGION_SKY: 0, REGION_GROUND: 0}
        for cell in self._cells:
            n_cells[cell[0]] += 1
        per_cell = {
            REGION_SKY: sky_budget / max(n_cells[REGION_SKY], 1),
            REGION_GROUND: ground_budget / max(n_cells[REGION_GROUND], 1),
        }
        counts = self._cell_counts()
        todo = []
        for cell in self._cells:
            want = per_cell[cell[0]]
            have = counts[cell[5]]
            if want - have >= max(1.0, 0.25 * want):
                todo.append((cell, int(np.ceil(want - have))))
        return todo

    def _cell_corners(
        self, roi: np.ndarray, mask: np.ndarray, region: int, n: int, quality: float
    ) -> tuple[np.ndarray | None, bool]:
        """Harris corners of one cell, and whether the small-block retry was made."""
        p = self.preset
        found = cv2.goodFeaturesToTrack(
            roi,
            maxCorners=n,
            qualityLevel=quality,
            minDistance=max(p.min_distance, 1.0),
            mask=mask,
            blockSize=p.block_size,
            useHarrisDetector=True,
            k=0.04,
        )
        small = p.starved_block_size
        if not (
            region == REGION_GROUND
            and 0 < small < p.block_size
            and (found is None or 2 * len(found) < n)
        ):
            return found, False
        # Starved ground (weak night texture): the dissertation's large Harris block averages
        # the faint road grain away (low: 3-8 ground corners instead of 45). A small block
        # finds the corners that are there; they are tracked, aged and checked
        # forward-backward like any other.
        retry = cv2.goodFeaturesToTrack(
            roi,
            maxCorners=n,
            qualityLevel=quality,
            minDistance=max(p.starved_min_distance or p.min_distance, 1.0),
            mask=mask,
            blockSize=small,
            useHarrisDetector=True,
            k=0.04,
        )
        if retry is not None and (found is None or len(retry) > len(found)):
            found = retry
        return found, True

    def _append(self, pts: np.ndarray, reg: np.ndarray) -> None:
        """Add newly detected features (age 0, not in the keyframe)."""
        self.pts = np.concatenate([self.pts, pts])
        if self.undistort is not None:
            self.und = np.concatenate([self.und, self.undistort(pts)])
        self.age = np.concatenate([self.age, np.zeros(len(pts), np.int32)])
        self.region = np.concatenate([self.region, reg])
        nan = np.full((len(pts), 2), np.nan, np.float32)
        self.key_px = np.concatenate([self.key_px, nan])
        self.anchor_px = np.concatenate([self.anchor_px, nan])
        self.parallax = np.concatenate([self.parallax, np.zeros((len(pts), 2))])
        self.lift = np.concatenate([self.lift, np.zeros((len(pts), 4))])

    def _cell_counts(self) -> np.ndarray:
        n = len(self._cells)
        if not len(self.pts):
            return np.zeros(n, np.int64)
        if self._cell_lut is None:
            lut = np.full((self.height, self.width), n, np.int32)
            for _, x0, y0, x1, y1, idx in self._cells:
                lut[y0:y1, x0:x1] = idx
            self._cell_lut = lut
        iu = np.clip(self.pts[:, 0].astype(np.int32), 0, self.width - 1)
        iv = np.clip(self.pts[:, 1].astype(np.int32), 0, self.height - 1)
        return np.bincount(self._cell_lut[iv, iu], minlength=n + 1)[:n]

    def _texture_mask(self, grey: np.ndarray) -> np.ndarray:
        """255 where the image has real local contrast (not sensor noise or a flat sky).

        goodFeaturesToTrack's quality level is relative to the strongest corner of the cell,
        so in a thermally uniform night sky it happily returns corners of noise and of the
        sensor's fixed pattern; the latter do not move and would vote for "no rotation".
        Each region is measured on its own, so the textured ground cannot lend the sky
        contrast across the dead zone."""
        mask = np.zeros((self.height, self.width), np.uint8)
        for y0, y1 in ((0, self.sky_row), (self.ground_row, self.height)):
            if y1 - y0 < 8:
                continue
            # the ground's threshold drops when it is starved (night: weak road texture)
            scale = self.contrast_scale if y0 == self.ground_row else 1.0
            thr = (float(self.preset.min_contrast) * scale) ** 2
            small = cv2.pyrDown(grey[y0:y1]).astype(np.float32)
            m = cv2.boxFilter(small, -1, (5, 5))
            m2 = cv2.boxFilter(small * small, -1, (5, 5))
            ok = ((m2 - m * m) > thr).astype(np.uint8) * 255
            mask[y0:y1] = cv2.resize(ok, (self.width, y1 - y0), interpolation=cv2.INTER_NEAREST)
        return mask

    def _gap_mask(self) -> np.ndarray:
        """255 where a new corner may go: away from live features."""
        mask = np.full((self.height, self.width), 255, np.uint8)
        m = self.lk_window // 2 + 2
        mask[:m] = 0
        mask[-m:] = 0
        mask[:, :m] = 0
        mask[:, -m:] = 0
        if len(self.pts):
            iu = np.clip(self.pts[:, 0].round().astype(int), 0, self.width - 1)
            iv = np.clip(self.pts[:, 1].round().astype(int), 0, self.height - 1)
            mask[iv, iu] = 0
            p = self.preset
            dist = p.min_distance
            if self.ground_starved and p.starved_min_distance > 0:
                dist = min(dist, p.starved_min_distance)
            r = int(max(p.gap_radius_px, dist))
            mask = cv2.erode(  # type: ignore[assignment]
                mask, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
            )
        return mask

    # ------------------------------------------------------------------ views
    def settled(self) -> bool:
        """The road has not moved in the image for SETTLED_FRAMES frames or more: the median
        ground feature is within SETTLED_PX of where it was when the image last moved.

        One frame's flow cannot tell a standing roller from a creeping one: sensor noise
        moves each feature by a tenth of a pixel at random. Over several frames the features'
        common displacement stays near zero while any real motion adds up. A settled image
        that drifts past SETTLED_PX slowly (a creep of `CREEP_PX_PER_FRAME`) stays settled."""
        now = self._settled_now()
        self._still_run = self._still_run + 1 if now else 0
        return now

    @property
    def still_frames(self) -> int:
        """Frames `settled` has said so in a row (the road has not moved since, beyond a
        creep)."""
        return self._still_run

    def _settled_now(self) -> bool:
        """`settled` of this frame, before the run of settled frames is counted."""
        gnd = (self.region == REGION_GROUND) & np.isfinite(self.anchor_px[:, 0])
        if np.count_nonzero(gnd) < MIN_ANCHORED:
            self._reanchor()
            return False
        # the common displacement: each feature's own noise walks it at random, a fifth of a
        # pixel in a few frames, and the median of thirty walks stays near zero
        d = np.median(self.pts[gnd] - self.anchor_px[gnd], axis=0)
        disp = float(np.hypot(d[0], d[1]))
        if disp > SETTLED_PX:
            # A settled image whose features pass SETTLED_PX slowly (below CREEP_PX_PER_FRAME
            # over the last frames, and by at most twice as much) stays settled from a new
            # anchor: the codec and the sensor pattern pull standing features by a tenth of a
            # pixel over a dozen frames. Unsettled there, the next frames' step noise (0.5 cm
            # at 320x240) read as motion: a centimetre or two of path at each stop. The rate
            # is judged again from the new anchor, so a real start, however slow, passes it
            # within a few frames; what the chain snapped to a standstill meanwhile, the next
            # keyframe's re-measurement puts back.
            age = self._anchor_age
            settled = age >= SETTLED_FRAMES or self._creep_grace
            # the rate over the last CREEP_WINDOW frames (a long standstill before a start
            # must not thin it out), from the anchor when it is younger
            hist = self._disp_hist  # (at most CREEP_WINDOW long)
            back = hist[0] if len(hist) == CREEP_WINDOW else np.zeros(2)
            rate = float(np.hypot(*(d - back))) / max(len(hist), 1)
            creeping = settled and rate < CREEP_PX_PER_FRAME and disp < 2.0 * SETTLED_PX
            self._reanchor()
            self._creep_grace = creeping
            return creeping
        self._disp_hist.append(d)
        if len(self._disp_hist) > CREEP_WINDOW:
            self._disp_hist.pop(0)
        self._anchor_age += 1
        if self._anchor_age >= SETTLED_FRAMES:
            self._creep_grace = False
        return self._anchor_age >= SETTLED_FRAMES or self._creep_grace

    def _reanchor(self) -> None:
        self.anchor_px = self.pts.copy()
        self._anchor_age = 0
        self._disp_hist = []

    def set_keyframe(self) -> None:
        """Remember where every live feature is now (the keyframe)."""
        self.key_px = self.pts.copy()

    def maturity(self) -> np.ndarray:
        return maturity_of(self.age)


# a ground feature whose patch is an edge (smaller / larger structure-tensor eigenvalue below
# this) cannot show motion along the edge (the motion fits drop it)
APERTURE_MIN_RATIO = 0.05


def _local_contrast(img: np.ndarray, sigma: float = 6.0) -> np.ndarray:
    """The image less its local mean (offset to mid-grey, 8-bit): a light that moves with the
    camera (headlights on the road at night) or a cloud's shadow changes the local mean from
    one frame to the next and Lucas-Kanade, which matches grey levels, follows it."""
    blur = cv2.GaussianBlur(img, (0, 0), sigma)
    return cv2.addWeighted(img, 1.0, blur, -1.0, 128.0)


def aperture_ratio(grey: np.ndarray, pts: np.ndarray, window: int) -> np.ndarray:
    """How well each point's patch pins motion in every direction: the smaller over the
    larger eigenvalue of the gradient structure tensor over `window` pixels (1 for an even
    corner, near 0 on a straight edge: a kerb, a long shadow line, a lane line's side). On
    an edge Lucas-Kanade cannot see motion along it (the aperture problem) and returns the
    start, which on a road edge parallel to the travel reads as travel lost."""
    n = len(pts)
    out = np.ones(n)
    if not n:
        return out
    h, w = grey.shape[:2]
    half = max(window // 2, 1)
    # each point's (window + 2)^2 patch, gathered at once (cheaper than filtering the image)
    r = np.arange(-half - 1, half + 2)
    xs = np.clip(np.rint(pts[:, 0]).astype(np.intp), 0, w - 1)
    ys = np.clip(np.rint(pts[:, 1]).astype(np.intp), 0, h - 1)
    rows = np.clip(ys[:, None] + r[None, :], 0, h - 1)
    cols = np.clip(xs[:, None] + r[None, :], 0, w - 1)
    patch = grey[rows[:, :, None], cols[:, None, :]].astype(np.float32)
    gx = patch[:, 1:-1, 2:] - patch[:, 1:-1, :-2]  # central differences
    gy = patch[:, 2:, 1:-1] - patch[:, :-2, 1:-1]
    sxx = (gx * gx).sum(axis=(1, 2))
    syy = (gy * gy).sum(axis=(1, 2))
    sxy = (gx * gy).sum(axis=(1, 2))
    tr = sxx + syy
    disc = np.sqrt(np.maximum((sxx - syy) ** 2 + 4.0 * sxy * sxy, 0.0))
    big = 0.5 * (tr + disc)
    small = 0.5 * (tr - disc)
    ok = big > 1e-6
    out[ok] = np.maximum(small[ok], 0.0) / big[ok]
    return out
