"""Revisits: a later pass re-measures its position along the lane against an earlier one."""

from __future__ import annotations

import math

import pytest

from app.core.ground import ground_from_picks
from app.core.vo.odometry import PoseIntegrator
from app.core.vo.revisit import FEED_M, FEED_SHARE, MIN_TRAVEL_SINCE_M, RevisitCorrector
from app.core.vo.tracker import Tracker, TrackerConfig


@pytest.fixture(scope="module")
def road():
    """A freeway scene, a tracker on it, and a function that gives a view's tracking image
    with the tracker's ground features of that view."""
    from app.core.simulate.render import Pose
    from app.core.simulate.scenarios import make_scenario

    sc = make_scenario("freeway-day-a", seconds=1)
    s = sc.setup
    ground = ground_from_picks(
        sc.camera, s["points_px"], s["lane_width_m"], s["d1_m"], s["d2_m"], s["d3_m"]
    )

    def view(y: float, x: float = 0.0):
        tracker = Tracker(sc.camera, ground, TrackerConfig(preset="high"))
        img = sc.renderer.render(Pose(x, y, 0.0), 0.0, None)
        tracker.process(img, 0.0)
        lk = tracker._tracking_image(tracker._work_image(img))
        return tracker, lk

    return view


def pose_at(x: float, y: float, heading: float = 0.0) -> PoseIntegrator:
    pose = PoseIntegrator()
    pose.x, pose.y, pose.heading = x, y, heading
    return pose


def laid_place(view, y0: float) -> RevisitCorrector:
    tracker, lk = view(y0)
    rv = RevisitCorrector(tracker.geometry, tracker.axis_rad)
    assert rv.lay(lk, pose_at(0.0, y0), tracker.jitter.current_homography(), tracker.ground_row)
    return rv


@pytest.mark.parametrize("true_dy, drift", [(0.0, 0.15), (0.25, -0.12), (-0.2, 0.3)])
def test_a_later_pass_measures_its_drift_against_a_place(road, true_dy, drift):
    """The roller is back `true_dy` from where the place was laid, but its pose has drifted
    `drift` along the lane: the match puts it back within a centimetre."""
    rv = laid_place(road, 5.0)
    rv.odometer += 50.0  # the passes in between
    tracker, lk = road(5.0 + true_dy)
    pose = pose_at(0.0, 5.0 + true_dy + drift)
    along = rv.measure(lk, pose, tracker.features, tracker.jitter.current_homography())
    assert along is not None
    assert along == pytest.approx(-drift, abs=0.01)
    assert rv.stats.matches == 1
    # the pending correction is a share of the match (places hold their own errors)
    assert 0 < rv.pending / -drift < 1.0


def test_the_correction_is_fed_a_little_at_a_time_along_the_travel(road):
    rv = laid_place(road, 5.0)
    rv.odometer += 50.0
    tracker, lk = road(5.1)
    pose = pose_at(0.0, 5.1 + 0.3)
    for _ in range(10):  # the same view matched again and again: the pending grows to it
        rv.measure(lk, pose, tracker.features, tracker.jitter.current_homography())
    assert rv.pending == pytest.approx(-0.3, abs=0.05)
    # along the roller's axis (the camera's pan against the picked rectangle)
    a = tracker.axis_rad
    step = FEED_M + FEED_SHARE * 0.6
    dx, dy = rv.feed(0.6)
    assert (dx, dy) == pytest.approx((step * math.sin(a), -step * math.cos(a)), abs=1e-9)
    total = dy
    while abs(rv.pending) > 1e-9:
        total += rv.feed(0.6)[1]
    assert total == pytest.approx(-0.3 * math.cos(a), abs=0.05)
    assert rv.feed(0.6) == (0.0, 0.0)


def test_a_place_of_the_same_pass_is_not_revisited(road):
    """Not until the roller has travelled on (another pass): a place just laid would only
    measure its own noise."""
    rv = laid_place(road, 5.0)
    rv.odometer += MIN_TRAVEL_SINCE_M / 2
    tracker, lk = road(5.0)
    pose = pose_at(0.0, 5.1)
    assert rv.measure(lk, pose, tracker.features, tracker.jitter.current_homography()) is None
    assert rv.stats.matches == 0 and rv.pending == 0.0


def test_no_place_is_matched_beyond_reach(road):
    rv = laid_place(road, 5.0)
    rv.odometer += 50.0
    tracker, lk = road(8.0)
    H = tracker.jitter.current_homography()
    assert rv.measure(lk, pose_at(0.0, 8.0), tracker.features, H) is None  # 3 m on
    assert rv.measure(lk, pose_at(0.0, 5.0, math.radians(10)), tracker.features, H) is None
    assert rv.stats.matches == 0 and rv.stats.rejected == 0


@pytest.mark.parametrize("threads", [0, 1])
def test_a_view_of_another_road_is_refused(road, threads):
    """The pose says the roller is back at the place, but the image is of the road 9 m on
    (a drift no pass can have): its look-alike texture does not track back to where it
    started, and nothing is corrected. (With OpenCV's threads off, a few such matches once
    passed the fit's checks and read 0.14 m.)"""
    import cv2

    before = cv2.getNumThreads()
    cv2.setNumThreads(threads)
    try:
        rv = laid_place(road, 5.0)
        rv.odometer += 50.0
        tracker, lk = road(14.0)
        pose = pose_at(0.0, 5.05)
        H = tracker.jitter.current_homography()
        assert rv.measure(lk, pose, tracker.features, H) is None
    finally:
        cv2.setNumThreads(before)
    assert rv.pending == 0.0
    assert rv.stats.rejected == 1 and rv.stats.matches == 0


def test_places_are_spaced_and_bounded_in_memory(road, monkeypatch):
    import app.core.vo.revisit as revisit

    tracker, lk = road(5.0)
    rv = RevisitCorrector(tracker.geometry, tracker.axis_rad)
    H = tracker.jitter.current_homography()
    gr = tracker.ground_row
    assert rv.lay(lk, pose_at(0.0, 5.0), H, gr)
    assert not rv.lay(lk, pose_at(0.0, 5.3), H, gr)  # within half the spacing
    assert rv.lay(lk, pose_at(0.0, 6.0), H, gr)
    assert rv.lay(lk, pose_at(1.9, 6.0), H, gr)  # the next strip
    per_place = rv.places[0].image.nbytes
    assert per_place == lk[gr:].nbytes  # only the road below the ground row is kept
    monkeypatch.setattr(revisit, "MEMORY_BYTES", 4 * per_place)
    assert rv.lay(lk, pose_at(0.0, 7.0), H, gr)
    assert not rv.lay(lk, pose_at(0.0, 8.0), H, gr)  # full: the earliest places are kept
    assert rv.stats.places == 4


def test_the_run_summary_reports_the_revisits(road):
    tracker, _ = road(5.0)
    assert tracker.stats()["revisits"] == {"places": 0, "matches": 0, "rejected": 0, "fed_m": 0.0}
    from app.core.simulate.scenarios import make_scenario

    sc = make_scenario("freeway-day-a", seconds=1)
    s = sc.setup
    ground = ground_from_picks(
        sc.camera, s["points_px"], s["lane_width_m"], s["d1_m"], s["d2_m"], s["d3_m"]
    )
    off = Tracker(sc.camera, ground, TrackerConfig(preset="high", revisits=False))
    assert off.keyframes.revisits is None and "revisits" not in off.stats()
