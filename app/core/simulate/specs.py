"""The roller scenarios' parameters (ScenarioSpec) and the table of named scenes (SCENARIOS)."""

from __future__ import annotations

from dataclasses import dataclass

from app.core.simulate.city import CITY_SCENARIOS, CitySpec


@dataclass(frozen=True)
class ScenarioSpec:
    name: str
    description: str
    site: str = "freeway"  # freeway | county
    concrete: bool = True  # old lanes of concrete slabs (freeway)
    lighting: str = "day"  # day | night
    lane_width_m: float = 3.66
    roller_width_m: float = 2.0
    pass_length_m: float = 63.0
    passes: int = 10
    strips: int = 2
    passes_per_strip: int = 2
    coverage_length_m: float | None = None
    speed_kmh: tuple[float, float] = (3.2, 5.8)
    pause_s: tuple[float, float] = (1.0, 3.0)
    required_passes: int = 4
    camera_height_m: float = 2.8
    hfov_deg: float = 36.0
    vfov_deg: float = 27.0
    horizon_fraction: float = 1.0 / 3.0  # horizon row / image height
    fps: float = 15.0
    distortion: tuple[float, ...] = (-0.12, 0.02, 0.0, 0.0, 0.0)
    joint_skew: float = 0.0
    d2_m: float = 12.0  # rectangle for the homography picks: distance ahead ...
    d3_m: float = 10.0  # ... and length
    world_seed: int = 0
    # heading of the roller against the mat at frame 0 (degrees, CCW positive); None: a seeded
    # random value of 0.4-2 degrees either way (real rollers never start exactly parallel)
    start_yaw_deg: float | None = None
    # the camera's yaw against the roller's axis (degrees, CCW positive): its pan at frame 0
    # is start yaw + mount yaw
    mount_yaw_deg: float = 0.0
    # how far the camera rides ahead (+) of the drum axle its frame turns about (m): 0 puts it
    # over the axle; on a real roller's cab it is 1-2 m, and the cab swings sideways by that
    # times every turn (common.camera_ahead_of_axle). The drum line is then that far behind
    # the camera (setup.json's reference_offset_m).
    camera_lever_m: float = 0.0


SCENARIOS: dict[str, ScenarioSpec | CitySpec] = {
    s.name: s
    for s in (
        ScenarioSpec(
            "freeway-day-a",
            "Freeway by day, concrete lanes beside the mat: 63 m passes, 631.5 m in all",
            pass_length_m=63.0,
            passes=10,
            coverage_length_m=631.5,
            world_seed=11,
        ),
        ScenarioSpec(
            "freeway-day-b",
            "Freeway by day, old asphalt lanes beside the mat: 88 m passes, 968 m in all",
            concrete=False,
            pass_length_m=88.0,
            passes=11,
            coverage_length_m=968.0,
            world_seed=22,
        ),
        ScenarioSpec(
            "county-day",
            "County road by day, trees and houses close by: 140 m passes, 699 m in all",
            site="county",
            concrete=False,
            lane_width_m=3.3,
            pass_length_m=140.0,
            passes=5,
            coverage_length_m=699.0,
            world_seed=33,
        ),
        ScenarioSpec(
            "freeway-night",
            "Freeway at night (thermally flat background, mat edges matter): 198 m passes, "
            "1779 m in all",
            lighting="night",
            pass_length_m=198.0,
            passes=9,
            coverage_length_m=1779.0,
            world_seed=44,
        ),
        ScenarioSpec(
            "demo-night",
            "Short night scene for the built-in demo: four 12 m passes on two strips",
            lighting="night",
            pass_length_m=12.0,
            passes=4,
            coverage_length_m=None,
            speed_kmh=(5.0, 5.8),
            pause_s=(1.0, 1.5),
            world_seed=55,
        ),
    )
}
SCENARIOS.update(CITY_SCENARIOS)


def scenario_names() -> list[str]:
    return list(SCENARIOS)
