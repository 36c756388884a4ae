"""Texture resolutions, the day and night looks and the road cross-sections (freeway, county road)."""

from __future__ import annotations

from dataclasses import dataclass

PROFILE_RES_M = 0.01
PROFILE_X0_M = -80.0
PROFILE_X1_M = 80.0
MACRO_RES_M = 0.05
GRAIN_A_RES_M = 0.02
GRAIN_SIZE = 1024  # texels: a 20.5 m period, below the non-periodic macro detail
RAGGED_RES_M = 0.01


@dataclass(frozen=True)
class Look:
    """Apparent intensities (counts) of the surfaces: base level and grain amplitude."""

    surfaces: dict  # kind -> (base, grain amplitude)
    paint: float  # paint minus pavement
    joint: float
    crack: float
    patch: float  # patch contrast (+-)
    stain: float
    mat_mottle: float  # thermal non-uniformity of the mat
    mat_cold_spot: float
    mat_edge_cooling: float
    sky_zenith: float
    sky_horizon: float
    clouds: float
    trees: tuple[float, float]  # level, texture
    buildings: tuple[float, float]
    towers: float
    poles: float
    field: float
    haze_m: float  # distance at which the ground is 63 % towards the horizon radiance
    noise: float  # temporal sensor noise (counts RMS)
    fixed_pattern: float  # fixed-pattern noise (counts RMS)


DAY = Look(
    surfaces={
        "mat": (198.0, 3.0),
        "concrete": (120.0, 6.0),
        "asphalt": (108.0, 11.0),
        "shoulder": (114.0, 11.0),
        "gravel": (100.0, 16.0),
        "grass": (86.0, 13.0),
        "milled": (96.0, 15.0),
        "barrier": (128.0, 6.0),
    },
    paint=18.0,
    joint=-40.0,
    crack=-16.0,
    patch=14.0,
    stain=-12.0,
    mat_mottle=3.5,
    mat_cold_spot=-9.0,
    mat_edge_cooling=-10.0,
    sky_zenith=34.0,
    sky_horizon=70.0,
    clouds=2.5,
    trees=(94.0, 11.0),
    buildings=(108.0, 12.0),
    towers=96.0,
    poles=112.0,
    field=84.0,
    haze_m=1500.0,
    noise=1.6,
    fixed_pattern=0.8,
)

NIGHT = Look(
    surfaces={
        "mat": (206.0, 2.5),
        "concrete": (80.0, 4.0),
        "asphalt": (74.0, 4.5),
        "shoulder": (76.0, 4.5),
        "gravel": (68.0, 6.0),
        "grass": (57.0, 5.0),
        "milled": (72.0, 6.0),
        "barrier": (78.0, 3.0),
    },
    paint=-6.0,
    joint=-8.0,
    crack=-6.0,
    patch=5.0,
    stain=-4.0,
    mat_mottle=3.0,
    mat_cold_spot=-8.0,
    mat_edge_cooling=-12.0,
    sky_zenith=44.0,
    sky_horizon=52.0,
    clouds=0.0,
    trees=(54.0, 1.5),
    buildings=(56.0, 2.0),
    towers=53.0,
    poles=55.0,
    field=55.0,
    haze_m=2500.0,
    noise=1.6,
    fixed_pattern=0.8,
)


@dataclass(frozen=True)
class Site:
    """The road's layout across x, relative to the mat's left edge (x = 0 there)."""

    name: str  # freeway | county
    stripes: tuple  # (x_from, x_to, kind) relative to the mat's left edge
    dashed_lines: tuple  # x of dashed paint lines (relative)
    solid_lines: tuple  # x of continuous paint lines (relative)
    transverse_joints_m: float  # spacing of slab joints on concrete (0: none)
    joint_skew: float  # joint slope dx/dy... as dy per metre across
    rumble_x: tuple  # (x_from, x_to) of a rumble strip, relative, or ()
    crack_density: float  # cracks per 100 m2 of old asphalt
    patch_density: float  # patches per 100 m2
    cylinder_radius_m: float
    tree_cover: float  # 0..1 share of azimuth with trees
    tree_height_m: tuple[float, float]
    buildings: int
    towers: int
    pole_spacing_m: float
    pole_x_m: tuple  # lateral positions of pole rows (relative to the mat's left edge)
    pole_height_m: float
    pole_arm_m: float = 0.0


def freeway_site(lane_width_m: float, concrete: bool, skew: float = 0.0) -> Site:
    w = lane_width_m
    old = "concrete" if concrete else "asphalt"
    return Site(
        name="freeway",
        stripes=(
            (-200.0, -13.3, "grass"),
            (-13.3, -12.8, "barrier"),
            (-12.8, -10.3, "shoulder"),
            (-10.3, -3.66, old),
            (-3.66, 0.0, old),
            (0.0, w, "mat"),
            (w, w + 3.0, "shoulder"),
            (w + 3.0, w + 4.2, "gravel"),
            (w + 4.2, 200.0, "grass"),
        ),
        dashed_lines=(-3.66 - 0.05,),
        solid_lines=(-10.3 + 0.2, w + 0.25),
        transverse_joints_m=4.57 if concrete else 0.0,
        joint_skew=skew,
        rumble_x=(w + 0.9, w + 1.3),
        crack_density=0.4 if concrete else 1.5,
        patch_density=0.15 if concrete else 0.4,
        cylinder_radius_m=260.0,
        tree_cover=0.35,
        tree_height_m=(7.0, 15.0),
        buildings=4,
        towers=3,
        pole_spacing_m=55.0,
        pole_x_m=(-11.8,),
        pole_height_m=11.0,
        pole_arm_m=2.5,
    )


def county_site(lane_width_m: float) -> Site:
    w = lane_width_m
    return Site(
        name="county",
        stripes=(
            (-200.0, -4.3, "grass"),
            (-4.3, -3.3, "gravel"),
            (-3.3, 0.0, "asphalt"),
            (0.0, w, "mat"),
            (w, w + 0.9, "gravel"),
            (w + 0.9, 200.0, "grass"),
        ),
        dashed_lines=(),
        solid_lines=(-0.12, -0.32, -3.1),
        transverse_joints_m=0.0,
        joint_skew=0.0,
        rumble_x=(),
        crack_density=4.0,
        patch_density=1.2,
        cylinder_radius_m=140.0,
        tree_cover=0.8,
        tree_height_m=(9.0, 22.0),
        buildings=7,
        towers=1,
        pole_spacing_m=42.0,
        pole_x_m=(-6.5,),
        pole_height_m=9.0,
        pole_arm_m=0.0,
    )
