"""Building a scene's world: the background panorama and build_world (profile, macro, grain, panorama)."""

from __future__ import annotations

import math

import cv2
import numpy as np

from app.core.simulate.textures.ground import World, _build_macro, _build_profile
from app.core.simulate.textures.noise import fractal_1d, periodic_noise, smooth_noise
from app.core.simulate.textures.site import GRAIN_A_RES_M, GRAIN_SIZE, RAGGED_RES_M, Look, Site


def _pano_trees(pano, site: Site, look: Look, z, az, corridor: float, rng) -> np.ndarray:
    """The skyline's tree crowns drawn over the panorama (a new array)."""
    rows, width = pano.shape
    r = site.cylinder_radius_m
    lo, hi = site.tree_height_m
    # skyline: tree crowns in groups (woods, hedgerows) with gaps (fields); the road corridor
    # ahead and behind stays open, the trees getting lower towards it (perspective)
    cover = fractal_1d(width, rng, octaves=4, base=20)
    threshold = np.quantile(cover, 1.0 - site.tree_cover)
    px_per_m = width / (2 * np.pi * r)
    tree_h = np.zeros(width)
    c = 0.0
    while c < width:
        ci = int(c) % width
        crown_m = rng.uniform(3.0, 9.0)
        if cover[ci] > threshold:
            h_m = rng.uniform(lo, hi)
            half = crown_m * px_per_m / 2
            cols_ = np.arange(int(c - half), int(c + half) + 1)
            u = (cols_ - c) / max(half, 1e-6)
            shape = h_m * (0.55 + 0.45 * np.sqrt(np.clip(1 - u * u, 0, 1)))
            idx = cols_ % width
            tree_h[idx] = np.maximum(tree_h[idx], shape)
        c += crown_m * px_per_m * rng.uniform(0.45, 0.9)
    # ragged crown outlines
    tree_h = np.where(tree_h > 0, tree_h + 0.35 * rng.standard_normal(width), 0.0)
    for centre in (math.pi / 2, -math.pi / 2):
        d = np.abs((az - centre + np.pi) % (2 * np.pi) - np.pi)
        taper = np.clip((d - corridor) / (3 * corridor), 0.0, 1.0)
        tree_h = tree_h * taper
    foliage = smooth_noise((rows, width), rng, 6.0) * look.trees[1] + smooth_noise(
        (rows, width), rng, 1.5
    ) * (look.trees[1] * 0.4)
    # crowns are warmer at the sunlit top in the day; trunks/shade darker near the ground
    shade = np.clip(z / max(hi, 1.0), 0, 1)[:, None] * (look.trees[1] * 0.6)
    trees = (z[:, None] < tree_h[None, :]) & (z[:, None] > -1.0)
    pano = np.where(trees, look.trees[0] + foliage + shade, pano).astype(np.float32)
    return pano


def _pano_buildings(pano, site: Site, look: Look, corridor: float, row_of, rng) -> None:
    """Buildings (walls, roofs, windows) drawn into the panorama in place."""
    width = pano.shape[1]
    r = site.cylinder_radius_m
    # buildings: boxes with some window / roof structure
    for _ in range(site.buildings):
        c = rng.uniform(0, width)
        if (
            min(
                abs(c / width * 2 * np.pi - math.pi / 2),
                abs(c / width * 2 * np.pi - 3 * math.pi / 2),
            )
            < corridor * 2
        ):
            continue
        house = site.name == "county"
        w_m = rng.uniform(9.0, 18.0) if house else rng.uniform(20.0, 45.0)
        h_m = rng.uniform(3.0, 6.0) if house else rng.uniform(6.0, 12.0)
        w_px = max(4, int(w_m / (2 * np.pi * r) * width))
        c0 = int(c) % max(1, width - w_px - 1)
        level = look.buildings[0] + rng.normal(0, look.buildings[1] * 0.5)
        r_ground = row_of(0.0)
        # walls: slightly uneven (materials, shade), darker at the base
        wall = level + smooth_noise((r_ground - row_of(h_m), w_px), rng, 3.0) * (
            look.buildings[1] * 0.3
        )
        pano[row_of(h_m) : r_ground, c0 : c0 + w_px] = wall
        if house:  # a pitched roof, warmer (sun on the shingles) or cooler at night
            ridge = h_m + rng.uniform(1.5, 3.0)
            roof_level = level + look.buildings[1] * 0.8
            for k in range(w_px):
                frac = 1.0 - abs(2.0 * k / max(1, w_px - 1) - 1.0)
                top = row_of(h_m + (ridge - h_m) * frac)
                pano[top : row_of(h_m), c0 + k] = roof_level
        else:  # a flat roof with a darker parapet line
            pano[row_of(h_m) : row_of(h_m) + 2, c0 : c0 + w_px] -= look.buildings[1]
        # windows: a grid of slightly warmer spots
        for zz in np.arange(1.2, h_m - 0.8, 3.0):
            rr = row_of(zz)
            for cc in range(c0 + 2, c0 + w_px - 2, 6):
                pano[rr - 2 : rr, cc : cc + 3] += look.buildings[1] * 0.7


def _build_panorama(site: Site, look: Look, camera_height: float, rng):
    """Panorama on a cylinder: columns = azimuth (0 at +x, CCW), rows = height z (top first)."""
    width = 8192
    r = site.cylinder_radius_m
    # rows are elevations seen from the cylinder's axis at camera height: uniform in angle
    eps_top = math.radians(15.0)
    eps_bot = -math.atan2(camera_height + 2.0, r)
    res = 2 * math.pi / width * 0.8
    rows = int(math.ceil((eps_top - eps_bot) / res))
    eps = eps_top - (np.arange(rows) + 0.5) * res
    z = camera_height + r * np.tan(eps)  # z of each row on the cylinder

    def row_of(z_m: float) -> int:
        return int((eps_top - math.atan2(z_m - camera_height, r)) / res)

    az = np.arange(width) * 2 * np.pi / width
    # sky: colder upwards (longer, colder atmospheric path); elevation from the cylinder centre
    elev = np.degrees(np.arctan2(z - camera_height, r))
    frac = np.clip(elev / 12.0, 0.0, 1.0) ** 0.6
    sky = look.sky_horizon + (look.sky_zenith - look.sky_horizon) * frac
    pano = np.repeat(sky[:, None], width, axis=1).astype(np.float32)
    if look.clouds > 0:
        clouds = smooth_noise((rows, width), rng, 60.0)
        pano += (np.clip(clouds, 0, None) * look.clouds * (z[:, None] > 8.0)).astype(np.float32)

    corridor = math.atan2(12.0, r)
    pano = _pano_trees(pano, site, look, z, az, corridor, rng)
    _pano_buildings(pano, site, look, corridor, row_of, rng)
    # distant towers / transmission pylons
    for _ in range(site.towers):
        c = int(rng.uniform(0, width))
        h_m = rng.uniform(20.0, 35.0)
        r0 = row_of(h_m)
        r1 = row_of(0.0)
        pano[r0:r1, c : c + 2] = look.towers
        pano[r0 + 3 : r0 + 5, c - 6 : c + 8] = look.towers
    # the ground seen beyond the cylinder radius: distant field
    ground = z[:, None] <= 0.0
    field_tex = smooth_noise((rows, width), rng, 4.0) * 3.0
    pano = np.where(ground, look.field + field_tex, pano)
    # soft horizon haze band
    haze = np.exp(-np.abs(z - 0.0) / 2.5)[:, None]
    pano = pano * (1 - 0.3 * haze) + look.sky_horizon * 0.3 * haze
    pano = cv2.GaussianBlur(pano.astype(np.float32), (0, 0), 0.7)
    return np.ascontiguousarray(pano, dtype=np.float32), eps_top, res


def build_world(
    site: Site,
    look: Look,
    lane_width_m: float,
    mat_left_x_m: float,
    y_range_m: tuple[float, float],
    camera_height_m: float,
    seed: int,
) -> World:
    rng = np.random.default_rng([seed, 31337])
    x_range = (mat_left_x_m - 16.0, mat_left_x_m + lane_width_m + 16.0)
    profile = _build_profile(site, look, mat_left_x_m, lane_width_m, rng)
    macro = _build_macro(site, look, mat_left_x_m, lane_width_m, *y_range_m, *x_range, rng)
    grain_a = periodic_noise(GRAIN_SIZE, rng, 0.03, 0.35, GRAIN_A_RES_M)
    # aggregate: a few bright/dark stones make the grain less Gaussian
    grain_a = (grain_a + 0.35 * np.sign(grain_a) * grain_a**2).astype(np.float32)
    grain_a /= grain_a.std()
    y_mid = 0.5 * (y_range_m[0] + y_range_m[1])
    pano, eps_top, res = _build_panorama(site, look, camera_height_m, rng)
    n_rag = int((y_range_m[1] - y_range_m[0]) / RAGGED_RES_M) + 1
    ragged = np.zeros((1, n_rag, 2), np.float32)
    for ch in range(2):
        fine = smooth_noise((n_rag, 1), rng, 4.0)[:, 0] * 0.006  # 4 cm grain, 6 mm RMS
        mid = smooth_noise((n_rag, 1), rng, 40.0)[:, 0] * 0.008  # 40 cm, 8 mm
        slow = smooth_noise((n_rag, 1), rng, 1500.0)[:, 0] * 0.01  # 15 m straightness, 1 cm
        ragged[0, :, ch] = fine + mid + slow
    poles = []
    if site.pole_spacing_m > 0:
        for xp in site.pole_x_m:
            off = rng.uniform(0, site.pole_spacing_m)
            for yp in np.arange(y_range_m[0] - 100 + off, y_range_m[1] + 150, site.pole_spacing_m):
                poles.append((mat_left_x_m + xp, yp))
    return World(
        site=site,
        look=look,
        lane_width_m=lane_width_m,
        mat_left_x_m=mat_left_x_m,
        y_range_m=y_range_m,
        x_range_m=x_range,
        profile=profile,
        macro=macro,
        grain_a=grain_a,
        panorama=pano,
        pano_eps_top_rad=eps_top,
        pano_res_rad=res,
        cylinder_centre=(mat_left_x_m + lane_width_m / 2, y_mid),
        poles=np.array(poles, dtype=np.float64).reshape(-1, 2),
        ragged=np.ascontiguousarray(ragged),
    )
