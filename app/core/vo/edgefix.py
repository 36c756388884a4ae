"""The mat-edge absolute reference: where the known edges are, heading and lateral position.

The ground plane's rectangle was picked on the two mat edges, so in the set-up frame they are
the lines x = -d1 and x = W - d1. Each (few) frame(s) the edges are traced to sub-pixel
precision near where the pose predicts them (`matedges.trace_edges`); an edge not found that
way is searched with the dissertation's Canny + Hough in a band around its prediction. Every
edge found is an absolute fix of heading and lateral position, which a complementary filter
(`heading.PoseFilter`) blends into the pose, so drift stops while an edge is in view. While
vibrating without a sky, both traced edges' vanishing point also measures the camera's pitch.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from app.core.vo.features import Preset
from app.core.vo.geometry import ViewGeometry
from app.core.vo.heading import PoseFilter
from app.core.vo.jitter import JitterEstimator
from app.core.vo.matedges import (
    EdgeFix,
    EdgeTrace,
    detect_edge_segments,
    edge_band_mask,
    measure_edges,
    trace_edges,
    vanishing_pitch,
)
from app.core.vo.odometry import PoseIntegrator

HOUGH_EVERY = 4  # frames between Hough searches for a lost (or unknown) edge


def reference_edges(ground: Any) -> list[float]:
    """The mat edges' x (m, set-up frame) from the ground plane's pick inputs; [] if unknown.

    Reads a dict of inputs (`lane_width_m`, `d1_m`) or an object with those attributes."""
    inputs = getattr(ground, "inputs", None) or {}
    try:
        if isinstance(inputs, dict):
            lane, d1 = float(inputs["lane_width_m"]), float(inputs["d1_m"])
        else:
            lane, d1 = float(inputs.lane_width_m), float(inputs.d1_m)
    except (AttributeError, KeyError, TypeError, ValueError):
        return []
    if math.isfinite(lane) and math.isfinite(d1) and lane > 0:
        return [-d1, lane - d1]
    return []


class EdgeFixer:
    """Finds the mat edges each (few) frame(s) and corrects the pose towards them."""

    def __init__(
        self, geometry: ViewGeometry, edges: list[float], width: int, height: int, ground_row: int
    ):
        self.geometry = geometry
        self.reference_edges = list(edges)
        self.width, self.height = width, height
        self.filter = PoseFilter()
        self.frames_without_fix = 0
        self.last_fixes: list[EdgeFix] = []
        self._last_lines = np.zeros((0, 4), np.float32)
        self.y_range = self._range(ground_row)

    def set_ground_row(self, ground_row: int) -> None:
        self.y_range = self._range(ground_row)

    def _range(self, ground_row: int) -> tuple[float, float]:
        """Ground distances (m) over which mat edges are traced: from the bottom of the image
        to about 25 m (further, a pixel covers too much road to add precision)."""
        geo = self.geometry
        u = self.width / 2.0
        rows = np.array([[u, self.height - 2.0], [u, float(ground_row)]])
        g = geo.to_ground(geo.undistort(rows))
        near = float(g[0, 1]) if np.isfinite(g[0, 1]) else 5.0
        far = float(g[1, 1]) if np.isfinite(g[1, 1]) else 15.0
        return near + 0.3, float(np.clip(max(far, 25.0), near + 3.0, 25.0))

    def exclusion_band(
        self, pose: PoseIntegrator, jitter: JitterEstimator, ground_row: int, width_m: float
    ) -> np.ndarray | None:
        """Mask (ground rows) of the road within `width_m` of a known edge, or None."""
        return edge_band_mask(
            self.geometry,
            jitter.current_homography(),
            ground_row,
            self.reference_edges,
            pose.heading,
            pose.x,
            width_m,
        )

    def exclusion_mask(
        self, pose: PoseIntegrator, jitter: JitterEstimator, ground_row: int, width_m: float
    ) -> np.ndarray | None:
        """A full-image mask (0 = no new corners) of the road near the known edges."""
        band = self.exclusion_band(pose, jitter, ground_row, width_m)
        if band is None:
            return None
        full = np.full((self.height, self.width), 255, np.uint8)
        full[ground_row:][band > 0] = 0
        return full

    def measure(
        self,
        grey: np.ndarray,
        index: int,
        dt: float,
        ground_row: int,
        pose: PoseIntegrator,
        jitter: JitterEstimator,
        preset: Preset,
        sky_missing: bool,
    ) -> tuple[list[EdgeFix], np.ndarray]:
        """This frame's edge fixes and the line segments to show (raw px of the work image).

        Edges every `edge_every` frames (5 fixes a second are plenty to stop drift), every
        frame while one is lost; also every frame while vibrating without a sky (night): the
        edges' vanishing point is then the best measure of the pitch."""
        fixes: list[EdgeFix] = []
        lines: list[np.ndarray] = []
        segments = np.zeros((0, 4), np.float32)
        edge_frame = (
            index % max(1, preset.edge_every) == 0
            or self.frames_without_fix > 0
            or (jitter.active and sky_missing)
        )
        if self.reference_edges and edge_frame:
            lost_s = self.frames_without_fix * dt
            h1 = jitter.current_homography()  # (before the vanishing point moves the level)
            traced, untraced = self._trace(grey, pose, h1, lost_s, fixes, lines)
            if len(traced) >= 2 and jitter.active:
                vp = vanishing_pitch(traced, self.geometry, preset.vp_point_sigma_px)
                if vp is not None:
                    jitter.fix_pitch(*vp)
            if untraced and index % HOUGH_EVERY == 0:
                segments = self._search(grey, ground_row, pose, h1, preset, lost_s, untraced)
                if len(segments):
                    band = min(0.35 + 0.1 * lost_s, 1.5)
                    fixes += measure_edges(
                        segments,
                        self.geometry,
                        h1,
                        pose.heading,
                        pose.x,
                        untraced,
                        gate_m=band,
                        gate_rad=math.radians(min(2.0 + 1.0 * lost_s, 12.0)),
                    )
        elif not self.reference_edges and index % HOUGH_EVERY == 0:
            segments = detect_edge_segments(grey, ground_row, preset)
        elif not edge_frame:
            segments = self._last_lines
        if lines:
            segments = np.concatenate([np.array(lines, np.float32), segments])
        if edge_frame:
            self.frames_without_fix = 0 if fixes else self.frames_without_fix + 1
            self._last_lines = segments
        self.last_fixes = fixes
        return fixes, segments

    def _trace(
        self,
        grey: np.ndarray,
        pose: PoseIntegrator,
        h1: np.ndarray,
        lost_s: float,
        fixes: list[EdgeFix],
        lines: list[np.ndarray],
    ) -> tuple[list[EdgeTrace], list[float]]:
        """Sub-pixel traces of the known edges near their prediction: (traced, untraced)."""
        search = min(0.3 + 0.1 * lost_s, 1.2)
        gate_rad = math.radians(min(2.0 + 1.0 * lost_s, 12.0))
        untraced: list[float] = []
        traced: list[EdgeTrace] = []
        all_traces = trace_edges(
            grey,
            self.geometry,
            h1,
            self.reference_edges,
            pose.heading,
            pose.x,
            self.y_range,
            search,
        )
        for ref, trace in zip(self.reference_edges, all_traces, strict=False):
            f = trace.fix
            if (
                f is not None
                and abs(f.heading_rad - pose.heading) < gate_rad
                and abs(f.camera_x_m - pose.x) < search + 0.1
            ):
                fixes.append(f)
                lines.append(trace.line_raw)
                traced.append(trace)
            else:
                untraced.append(ref)
        return traced, untraced

    def _search(
        self,
        grey: np.ndarray,
        ground_row: int,
        pose: PoseIntegrator,
        h1: np.ndarray,
        preset: Preset,
        lost_s: float,
        untraced: list[float],
    ) -> np.ndarray:
        """Canny + Hough segments in a band around the lost edges' prediction."""
        band = min(0.35 + 0.1 * lost_s, 1.5)
        mask = edge_band_mask(
            self.geometry,
            h1,
            ground_row,
            untraced,
            pose.heading,
            pose.x,
            band,
        )
        if mask is None:
            return np.zeros((0, 4), np.float32)
        return detect_edge_segments(grey, ground_row, preset, mask)

    def correct(self, pose: PoseIntegrator, fixes: list[EdgeFix], moving: bool) -> None:
        """Blend the fixes into the pose (lateral position only while moving)."""
        corr_h, corr_x = self.filter.correction(pose.heading, pose.x, fixes, moving)
        pose.nudge(corr_h, corr_x)
