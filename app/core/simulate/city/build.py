"""Building a street world for a spec: rasters, paint, facades, trees, parked cars, the sky and skyline."""

from __future__ import annotations

import math

import cv2
import numpy as np

from app.core.simulate.city.spec import (
    CRACK_SIZE,
    GRAIN_RES_M,
    GRAIN_SIZE,
    LOOKS,
    MAP_RES_M,
    MAX_LEAD_M,
    MAX_TAIL_M,
    ROAD_B_LENGTH_M,
    ROAD_C,
    SIDEWALK_L,
    SIDEWALK_R,
    SURFACES,
    TURN_RADIUS_M,
    CityLook,
    CitySpec,
)
from app.core.simulate.city.sprites import _facade, _pyramid, _sky, _tree_sprites
from app.core.simulate.city.world import (
    CityWorld,
    Road,
    Solid,
    _fill_rect,
    _poly_px,
    _roads,
    _to_px,
)
from app.core.simulate.textures import periodic_noise, smooth_noise


def _ground_rasters(
    roads: list[Road], look: CityLook, rng: np.random.Generator, shape: tuple[int, int], x0, y0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The ground zones (1 road, 2 sidewalk), albedo, grain amplitude and crack share rasters."""
    rows, cols = shape
    zone = np.zeros((rows, cols), np.uint8)
    albedo = np.full((rows, cols), look.verge, np.float32)
    albedo += smooth_noise((rows, cols), rng, 30.0) * 8.0
    amp = np.full((rows, cols), 0.9, np.float32)
    for rd in roads:
        for band in (SIDEWALK_L, SIDEWALK_R):
            rect = rd.rect(*band)
            _fill_rect(zone, rect, 2, x0, y0)
            _fill_rect(albedo, rect, look.sidewalk, x0, y0)
            _fill_rect(amp, rect, 0.5, x0, y0)
    for rd in roads:
        rect = rd.rect(*ROAD_C)
        _fill_rect(zone, rect, 1, x0, y0)
        _fill_rect(albedo, rect, look.asphalt, x0, y0)
        gfac = SURFACES[rd.surface][0]
        _fill_rect(amp, rect, gfac, x0, y0)
    road = zone == 1
    side = zone == 2
    crack_q = np.zeros((rows, cols), np.uint8)
    # paver joints on the sidewalks (every 0.3 m: a fine repeated pattern)
    rr, cc = np.nonzero(side)
    joint = ((rr % 3) == 0) | ((cc % 3) == 0)
    albedo[rr[joint], cc[joint]] -= 14.0
    # large-scale variation of the road (wear, tyre tracks, repairs)
    albedo += road * smooth_noise((rows, cols), rng, 60.0) * 7.0
    for rd in roads:
        _road_wear(rd, look, rng, albedo, amp, crack_q, x0, y0)
    _oil_stains(roads, look, rng, albedo, x0, y0)
    return zone, albedo, amp, crack_q


def _road_wear(rd: Road, look: CityLook, rng, albedo, amp, crack_q, x0, y0) -> None:
    """One road's patches, sealed cracks and (concrete) transverse joints, drawn in place."""
    gfac, cfac, patches = SURFACES[rd.surface]
    _fill_rect(crack_q, rd.rect(*ROAD_C), int(round(63 * min(1.0, cfac))), x0, y0)
    length = rd.a1 - rd.a0
    for _ in range(int(patches * length / 100.0)):
        a = rng.uniform(rd.a0, rd.a1)
        c = rng.uniform(ROAD_C[0], ROAD_C[1] - 1.0)
        la, lc = rng.uniform(1.0, 8.0), rng.uniform(0.8, 3.5)
        value = look.patch * rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 1.2)
        rect = rd.rect(c, min(ROAD_C[1], c + lc), a, a + la)
        xa, xb, ya, yb = rect
        sl = (
            slice(max(0, int((ya - y0) / MAP_RES_M)), max(0, int((yb - y0) / MAP_RES_M))),
            slice(max(0, int((xa - x0) / MAP_RES_M)), max(0, int((xb - x0) / MAP_RES_M))),
        )
        albedo[sl] += value
        amp[sl] *= rng.uniform(0.5, 1.6)
    # sealed cracks: long dark tar lines, wavy
    for _ in range(int(cfac * length / 12.0)):
        a = rng.uniform(rd.a0, rd.a1)
        c = rng.uniform(ROAD_C[0], ROAD_C[1])
        pts = []
        ang = rng.uniform(-0.6, 0.6) + (0.0 if rng.random() < 0.6 else math.pi / 2)
        for _k in range(int(rng.integers(6, 30))):
            pts.append(rd.world(a, c))
            ang += rng.normal(0.0, 0.25)
            a += 0.5 * math.cos(ang)
            c += 0.5 * math.sin(ang)
        cv2.polylines(
            albedo, [_poly_px(pts, x0, y0)], False, look.asphalt - 45.0, 1, cv2.LINE_AA, 4
        )
    # concrete: transverse joints every 5 m across the road
    if rd.surface == "concrete":
        for a in np.arange(rd.a0, rd.a1, 5.0):
            pts = [rd.world(a, ROAD_C[0]), rd.world(a, ROAD_C[1])]
            cv2.polylines(
                albedo, [_poly_px(pts, x0, y0)], False, look.asphalt - 40.0, 1, cv2.LINE_AA, 4
            )


def _oil_stains(roads: list[Road], look: CityLook, rng, albedo, x0, y0) -> None:
    """Oil stains in the lane centres, drawn in place."""
    for rd in roads:
        for _ in range(int((rd.a1 - rd.a0) / 6.0)):
            a = rng.uniform(rd.a0, rd.a1)
            c = rng.choice([0.0, -3.5]) + rng.normal(0.0, 0.3)
            px = _to_px(rd.world(a, c), x0, y0)
            cv2.ellipse(
                albedo,
                (int(px[0]), int(px[1])),
                (int(rng.integers(2, 7)), int(rng.integers(3, 12))),
                0.0 if rd.axis == "y" else 90.0,
                0,
                360,
                look.asphalt - rng.uniform(8, 25),
                -1,
                cv2.LINE_AA,
            )


def _buildings(
    roads: list[Road], look: CityLook, rng: np.random.Generator
) -> tuple[list[Solid], list[tuple[float, float, float, float]]]:
    """Two rows of buildings along both sides of every road, clear of the streets: (solids,
    footprints)."""
    solids: list[Solid] = []
    footprints: list[tuple[float, float, float, float]] = []
    clear = [rd.rect(SIDEWALK_L[0] - 1.0, SIDEWALK_R[1] + 1.0) for rd in roads]

    def free(rect, margin=0.5) -> bool:
        xa, xb, ya, yb = rect
        for ca, cb, da, db in clear + footprints:
            if xa < cb + margin and xb > ca - margin and ya < db + margin and yb > da - margin:
                return False
        return True

    for rd in roads:
        for sidesign in (1.0, -1.0):
            for row_c in ((9.5, 16.0), (28.0, 45.0)):
                a = rd.a0 + rng.uniform(0, 8)
                while a < rd.a1:
                    width = rng.uniform(8.0, 24.0)
                    depth = rng.uniform(8.0, 18.0)
                    front = rng.uniform(*row_c) + (1.0 if sidesign < 0 else 0.0)
                    c0 = sidesign * front
                    c1 = sidesign * (front + depth)
                    rect = rd.rect(min(c0, c1), max(c0, c1), a, a + width)
                    if free(rect) and rng.random() < 0.85:
                        height = (
                            rng.uniform(6.0, 24.0) if row_c[0] < 20 else rng.uniform(12.0, 40.0)
                        )
                        xa, xb, ya, yb = rect
                        tex_x = _pyramid(_facade(yb - ya, height, rng, look))  # faces normal to x
                        tex_y = _pyramid(_facade(xb - xa, height, rng, look))  # faces normal to y
                        solids.append(
                            Solid("box", xa, xb, ya, yb, 0.0, height, 0.0, (tex_x, tex_y))
                        )
                        footprints.append(rect)
                    a += width + rng.uniform(1.5, 10.0)
    return solids, footprints


def _street_furniture(
    roads: list[Road], look: CityLook, rng: np.random.Generator, solids: list[Solid], footprints
) -> list[tuple[float, float]]:
    """Street trees on the sidewalks and in the front yards and lamp posts (appended to
    `solids`); returns the lamp heads."""
    lamps = []
    for rd in roads:
        _street_trees(rd, roads, look, rng, solids, footprints)
        for a in np.arange(rd.a0 + rng.uniform(0, 30), rd.a1, 30.0):
            for c_pole, arm in ((4.6, -1.4), (-5.9, 1.4)):
                xw, yw = rd.world(a + (15.0 if c_pole < 0 else 0.0), c_pole)
                in_road = any(
                    q.rect(*ROAD_C)[0] < xw < q.rect(*ROAD_C)[1]
                    and q.rect(*ROAD_C)[2] < yw < q.rect(*ROAD_C)[3]
                    for q in roads
                )
                if in_road:
                    continue
                solids.append(
                    Solid("box", xw - 0.08, xw + 0.08, yw - 0.08, yw + 0.08, 0.0, 7.0, 95.0)
                )
                hx, hy = rd.world(a + (15.0 if c_pole < 0 else 0.0), c_pole + arm)
                solids.append(
                    Solid(
                        "box",
                        min(xw, hx) - 0.1,
                        max(xw, hx) + 0.1,
                        min(yw, hy) - 0.1,
                        max(yw, hy) + 0.1,
                        6.85,
                        7.05,
                        look.lamp,
                    )
                )
                lamps.append((hx, hy))
    return lamps


def _street_trees(rd: Road, roads: list[Road], look: CityLook, rng, solids, footprints) -> None:
    """One road's trees (a trunk box and a crown), off the roads and the buildings."""
    for c_tree in (6.4, -7.7, 11.5, -12.0):
        a = rd.a0 + rng.uniform(0, 10)
        while a < rd.a1:
            xw, yw = rd.world(a, c_tree + rng.normal(0, 0.2))
            in_road = any(
                q.rect(*ROAD_C)[0] - 0.5 < xw < q.rect(*ROAD_C)[1] + 0.5
                and q.rect(*ROAD_C)[2] - 0.5 < yw < q.rect(*ROAD_C)[3] + 0.5
                for q in roads
            )
            in_house = any(
                fa - 1 < xw < fb + 1 and ga - 1 < yw < gb + 1 for fa, fb, ga, gb in footprints
            )
            if not in_road and not in_house and rng.random() < (0.75 if abs(c_tree) < 9 else 0.4):
                radius = rng.uniform(1.6, 3.6)
                zc = radius + rng.uniform(2.2, 4.0)
                solids.append(
                    Solid(
                        "box",
                        xw - 0.15,
                        xw + 0.15,
                        yw - 0.15,
                        yw + 0.15,
                        0.0,
                        zc - 0.6 * radius,
                        look.tree * 0.7,
                    )
                )
                solids.append(
                    Solid(
                        "tree",
                        centre=(xw, yw, zc),
                        radius=radius,
                        sprite=int(rng.integers(0, 4)),
                    )
                )
            a += rng.uniform(8.0, 15.0)


def _parked_cars(
    roads: list[Road], look: CityLook, rng: np.random.Generator, solids: list[Solid], albedo, x0, y0
) -> None:
    """Parked cars in the parking lanes (not in front of junctions or crossings), appended to
    `solids`, with their dark footprint on the albedo."""
    for rd in roads:
        a = rd.marks[0] + rng.uniform(0, 5)
        while a < rd.marks[1] - 5.0:
            length = rng.uniform(4.0, 4.9)
            near_cross = any(abs(a - z) < 8.0 for z in rd.zebra_at + rd.stop_at)
            if rng.random() < 0.6 and not near_cross:
                value = rng.uniform(*look.car)
                c0, c1 = 2.15, 3.95
                xa, xb, ya, yb = rd.rect(c0, c1, a, a + length)
                body = Solid("box", xa, xb, ya, yb, 0.3, 1.0, value, layer=1)
                solids.append(body)
                if rd.axis == "y":
                    cab = (xa + 0.15, xb - 0.15, ya + 1.0, yb - 1.1)
                else:
                    cab = (xa + 1.0, xb - 1.1, ya + 0.15, yb - 0.15)
                solids.append(Solid("box", *cab, 1.0, 1.45, value * 0.55, anchor=body, layer=2))
                solids.append(
                    Solid(
                        "box",
                        xa + 0.05,
                        xb - 0.05,
                        ya + 0.05,
                        yb - 0.05,
                        0.0,
                        0.3,
                        25.0,
                        anchor=body,
                    )
                )
                footprints_car = (xa, xb, ya, yb)
                _fill_rect(albedo, footprints_car, look.asphalt * 0.35, x0, y0)
            a += length + rng.uniform(0.8, 6.0)


def _sunlight(
    look: CityLook, rng: np.random.Generator, solids: list[Solid], shape: tuple[int, int], x0, y0
) -> tuple[np.ndarray, np.ndarray]:
    """The sun's direction and the sunlit share of the ground (shadows of the solids and the
    tree crowns, dappled, with soft penumbrae)."""
    rows, cols = shape
    el = math.radians(look.sun_elevation_deg)
    az = math.radians(look.sun_azimuth_deg)
    sun_dir = np.array([math.cos(el) * math.sin(az), math.cos(el) * math.cos(az), math.sin(el)])
    sunlit = np.ones((rows, cols), np.float32)
    crowns = np.zeros((rows, cols), np.float32)
    if look.sun > 0 and el > 0:
        off = -sun_dir[:2] / math.tan(el)  # ground offset of the shadow per metre of height
        for sd in solids:
            if sd.kind == "tree":
                cxw, cyw, zc = sd.centre
                px = _to_px((cxw + off[0] * zc, cyw + off[1] * zc), x0, y0)
                axes = (
                    int(sd.radius / MAP_RES_M),
                    int(sd.radius / MAP_RES_M / max(0.35, math.sin(el)) * 0.8),
                )
                ang = math.degrees(math.atan2(off[1], off[0])) + 90.0
                cv2.ellipse(
                    crowns, (int(px[0]), int(px[1])), axes, ang, 0, 360, 1.0, -1, cv2.LINE_AA
                )
                continue
            base = [(sd.x0, sd.y0), (sd.x1, sd.y0), (sd.x1, sd.y1), (sd.x0, sd.y1)]
            top = [(x + off[0] * sd.z1, y + off[1] * sd.z1) for x, y in base]
            hull = cv2.convexHull(_poly_px(base + top, x0, y0))
            cv2.fillConvexPoly(sunlit, hull, 0.0, cv2.LINE_AA, 4)
        # dappled light through the crowns, soft penumbrae
        holes = np.clip(smooth_noise((rows, cols), rng, 4.0) * 0.6 - 0.2, 0.0, 1.0)
        sunlit = np.minimum(sunlit, 1.0 - crowns * (1.0 - holes))
        sunlit = cv2.GaussianBlur(sunlit, (5, 5), 1.2)
    return sun_dir, sunlit


def _street_light(look: CityLook, lamp_arr: np.ndarray, shape: tuple[int, int], x0, y0):
    """Pools of street light under the lamp heads (0..1.5)."""
    rows, cols = shape
    light = np.zeros((rows, cols), np.float32)
    if look.street_lights > 0 and len(lamp_arr):
        sigma = 6.0 / MAP_RES_M
        g1 = np.asarray(cv2.getGaussianKernel(int(6 * sigma) | 1, sigma), np.float64)
        blob = (g1 @ g1.T).astype(np.float32)
        blob /= blob.max()
        half = blob.shape[0] // 2
        for lx, ly in lamp_arr:
            pc, pr = _to_px((lx, ly), x0, y0)
            c0, r0 = int(pc) - half, int(pr) - half
            ca, ra = max(0, c0), max(0, r0)
            cb, rb = min(cols, c0 + blob.shape[1]), min(rows, r0 + blob.shape[0])
            if cb > ca and rb > ra:
                light[ra:rb, ca:cb] += blob[ra - r0 : rb - r0, ca - c0 : cb - c0]
        light = np.clip(light * look.street_lights, 0.0, 1.5)
    return light


def _raster_levels(albedo, amp, sunlit, light) -> list[np.ndarray]:
    """The packed world raster and its halvings: albedo (counts), grain amplitude (x100),
    sunlit (x255), street light (x150)."""
    raster = np.dstack(
        [
            np.clip(albedo, 0, 255),
            np.clip(amp * 100.0, 0, 255),
            np.clip(sunlit * 255.0, 0, 255),
            np.clip(light * 150.0, 0, 255),
        ]
    ).astype(np.uint8)
    levels: list[np.ndarray] = [raster]
    for _ in range(6):
        h, w = levels[-1].shape[:2]
        half_size = (max(1, w // 2), max(1, h // 2))
        levels.append(np.asarray(cv2.resize(levels[-1], half_size, interpolation=cv2.INTER_AREA)))
    return levels


def _fine_tiles(rng: np.random.Generator) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The periodic aggregate grain tile and the crack tile (hairline cracks, potholes,
    manhole covers), as pyramids."""
    grain = periodic_noise(GRAIN_SIZE, rng, 0.012, 0.06, GRAIN_RES_M) * 0.8
    grain += periodic_noise(GRAIN_SIZE, rng, 0.08, 0.6, GRAIN_RES_M) * 0.45
    crack = np.zeros((CRACK_SIZE, CRACK_SIZE), np.float32)
    for _ in range(260):
        p = rng.uniform(0, CRACK_SIZE, 2)
        ang = rng.uniform(0, 2 * math.pi)
        walk: list[np.ndarray] = []
        for _k in range(int(rng.integers(10, 80))):
            walk.append(p.copy())
            ang += rng.normal(0.0, 0.35)
            p += 3.0 * np.array([math.cos(ang), math.sin(ang)])
        poly = np.round(np.array(walk) * 16).astype(np.int32) % (CRACK_SIZE * 16)
        # split where the walk wraps round the tile
        jumps = np.nonzero(np.abs(np.diff(poly, axis=0)).max(axis=1) > CRACK_SIZE * 8)[0]
        for seg in np.split(poly, jumps + 1):
            if len(seg) > 1:
                cv2.polylines(crack, [seg], False, -1.0, 1, cv2.LINE_AA, 4)
    for _ in range(25):  # potholes and ravelled spots
        ctr = (int(rng.integers(20, CRACK_SIZE - 20)), int(rng.integers(20, CRACK_SIZE - 20)))
        cv2.ellipse(
            crack,
            ctr,
            (int(rng.integers(4, 15)), int(rng.integers(4, 15))),
            float(rng.uniform(0, 180)),
            0,
            360,
            -0.8,
            -1,
            cv2.LINE_AA,
        )
    for _ in range(6):  # manhole covers (a bright ring and a ribbed lid)
        mx, my = int(rng.integers(40, CRACK_SIZE - 40)), int(rng.integers(40, CRACK_SIZE - 40))
        cv2.circle(crack, (mx, my), 16, 1.2, 2, cv2.LINE_AA)
        for k in range(-12, 13, 4):
            cv2.line(crack, (mx - 12, my + k), (mx + 12, my + k), 0.6, 1, cv2.LINE_AA)
    return _pyramid(grain, 9), _pyramid(crack, 9)


def build_city(
    spec: CitySpec, seed: int, start_world: tuple[float, float], moving: bool
) -> CityWorld:
    rng = np.random.default_rng([spec.world_seed, seed, 3131])
    look = LOOKS[spec.look]
    roads = _roads(spec.surfaces)
    x0, x1 = -45.0, 2 * TURN_RADIUS_M + ROAD_B_LENGTH_M + 50.0
    # the extent covers the longest route, so that the same world seed builds the same street
    # whatever the lead and tail (city-roller drives the city-car street)
    y0, y1 = -MAX_LEAD_M - 20.0, 2 * TURN_RADIUS_M + MAX_TAIL_M + 130.0
    cols = int(round((x1 - x0) / MAP_RES_M))
    rows = int(round((y1 - y0) / MAP_RES_M))
    zone, albedo, amp, crack_q = _ground_rasters(roads, look, rng, (rows, cols), x0, y0)
    road = zone == 1
    # ---- objects: buildings, trees, lamp posts, parked cars
    solids, footprints = _buildings(roads, look, rng)
    lamps = _street_furniture(roads, look, rng, solids, footprints)
    _parked_cars(roads, look, rng, solids, albedo, x0, y0)
    # ---- light: the sun's shadows, street lights
    sun_dir, sunlit = _sunlight(look, rng, solids, (rows, cols), x0, y0)
    lamp_arr = np.asarray(lamps, float).reshape(-1, 2)
    light = _street_light(look, lamp_arr, (rows, cols), x0, y0)
    zone = (zone | (crack_q * road).astype(np.uint8) << 2).astype(np.uint8)
    levels = _raster_levels(albedo, amp, sunlit, light)
    # ---- fine tiles: aggregate grain, cracks and manholes
    grain_lv, crack_lv = _fine_tiles(rng)
    sky, el0, sres = _sky(look, rng)
    return CityWorld(
        look,
        roads,
        x0,
        y0,
        levels,
        zone,
        grain_lv,
        crack_lv,
        solids,
        _tree_sprites(rng, look),
        sky,
        el0,
        sres,
        sun_dir,
        lamp_arr,
    )
