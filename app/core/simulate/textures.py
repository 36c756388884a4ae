"""The procedural world of a synthetic roller scene: ground textures and the distant background.

Everything is world-fixed and deterministic for a seed. The ground is the sum of
- a lateral *profile* (surface kinds across the road: the hot mat, the old lanes, shoulders,
  gravel, grass, continuous paint lines) as a fine 1-D table, pre-filtered per level so that
  the mat edges stay sharp near the camera and do not alias far away;
- a 2-D *macro* texture at 5 cm (joints, cracks, patches, stains, dashed paint, rumble strips
  on the cold pavement; thermal mottling, screed streaks and cold spots on the mat);
- a periodic *grain* tile (aggregate texture, 2 cm texels, a 20 m period hidden under the
  non-periodic macro detail); its amplitude comes from the profile (the mat is thermally
  smooth).
The background is a panorama on a vertical cylinder (tree lines, buildings, distant towers).
Pixel values are in display counts (0-255 after the camera's automatic gain).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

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


# --------------------------------------------------------------------- helpers
def periodic_noise(size: int, rng: np.random.Generator, lo_m: float, hi_m: float, res_m: float):
    """Unit-RMS periodic noise with wavelengths between lo_m and hi_m (band-pass in Fourier)."""
    white = rng.standard_normal((size, size))
    f = np.fft.fftfreq(size, d=res_m)
    fx, fy = np.meshgrid(f, f)
    fr = np.hypot(fx, fy)
    lo_f, hi_f = 1.0 / hi_m, 1.0 / lo_m
    band = np.exp(-((np.log(np.maximum(fr, 1e-9)) - np.log(math.sqrt(lo_f * hi_f))) ** 2) / 0.8)
    band[fr > hi_f * 1.5] = 0.0
    spec = np.fft.fft2(white) * band
    out = np.real(np.fft.ifft2(spec))
    out /= out.std() + 1e-12
    return out.astype(np.float32)


def smooth_noise(shape: tuple[int, int], rng: np.random.Generator, scale_px: float):
    """Unit-RMS smooth noise of the given correlation length (pixels), by upsampling."""
    h, w = shape
    # a dimension of 1 (a profile along one axis) is not stretched
    sh = 1 if h == 1 else max(2, int(h / scale_px) + 3)
    sw = 1 if w == 1 else max(2, int(w / scale_px) + 3)
    small = rng.standard_normal((sh, sw)).astype(np.float32)
    size = (1 if w == 1 else int(sw * scale_px), 1 if h == 1 else int(sh * scale_px))
    big = cv2.resize(small, size, interpolation=cv2.INTER_CUBIC)
    big = big.reshape(size[1], size[0])[:h, :w]
    big -= big.mean()
    return big / (big.std() + 1e-6)


def fractal_1d(n: int, rng: np.random.Generator, octaves: int = 7, base: int = 16) -> np.ndarray:
    """Periodic 1-D fractal noise of length n in [-1, 1]-ish."""
    out = np.zeros(n)
    amp = 1.0
    for o in range(octaves):
        k = base * 2**o
        pts = rng.standard_normal(k)
        xs = np.arange(n) * k / n
        i0 = np.floor(xs).astype(int) % k
        i1 = (i0 + 1) % k
        fr = xs - np.floor(xs)
        fr = fr * fr * (3 - 2 * fr)
        out += amp * (pts[i0] * (1 - fr) + pts[i1] * fr)
        amp *= 0.55
    return out / (np.abs(out).max() + 1e-9)


def downsample(img: np.ndarray, lx: int, ly: int) -> np.ndarray:
    """Box-filtered rip-map level: 2**lx times narrower, 2**ly times shorter."""
    h, w = img.shape[:2]
    nw = max(1, w >> lx)
    nh = max(1, h >> ly)
    if (nw, nh) == (w, h):
        return img
    return cv2.resize(img, (nw, nh), interpolation=cv2.INTER_AREA)


# --------------------------------------------------------------------- world
@dataclass
class World:
    site: Site
    look: Look
    lane_width_m: float
    mat_left_x_m: float  # world x of the mat's left edge (= -d1)
    y_range_m: tuple[float, float]  # extent of the macro texture along y
    x_range_m: tuple[float, float]
    profile: np.ndarray  # (1, n, 3) base, grain amplitude, mat share
    macro: np.ndarray  # (rows, cols, 2) pavement detail, mat detail
    grain_a: np.ndarray
    panorama: np.ndarray
    pano_eps_top_rad: float  # elevation of the panorama's top edge (from the cylinder axis)
    pano_res_rad: float
    cylinder_centre: tuple[float, float]
    poles: np.ndarray  # (N, 2) world x, y of pole bases
    # lateral raggedness of the edges and lines along y: (1, n, 2) metres, left / right of the
    # mat's centre line, sampled every RAGGED_RES_M from y_range_m[0]
    ragged: np.ndarray = None  # type: ignore[assignment]  # set by build_world
    _levels: dict = field(default_factory=dict, repr=False)

    def level(self, layer: str, lx: int, ly: int = 0) -> np.ndarray:
        key = (layer, lx, ly)
        img = self._levels.get(key)
        if img is None:
            base = {
                "profile": self.profile,
                "macro": self.macro,
                "grain_a": self.grain_a,
                "ragged": self.ragged,
            }[layer]
            one_d = layer in ("profile", "ragged")
            img = downsample(base, lx, 0 if one_d else ly)
            if one_d:  # two equal rows: bilinear sampling at row 0 then stays inside the table
                img = np.concatenate([img, img], axis=0)
            elif layer == "grain_a":
                # the periodic tile repeated (two periods along, two or three across, to
                # cover the widest band that still shows grain), so that a band's coordinates,
                # shifted by whole periods next to the origin, stay inside and OpenCV takes
                # its fast path
                img = np.tile(img, (2, 2 if lx < 2 else 3))
            img = np.ascontiguousarray(img)
            self._levels[key] = img
        return img

    def surface(self, kind: str) -> tuple[float, float]:
        return self.look.surfaces[kind]


def _build_profile(site: Site, look: Look, mat_left: float, lane_width: float, rng):
    n = int(round((PROFILE_X1_M - PROFILE_X0_M) / PROFILE_RES_M))
    xs = PROFILE_X0_M + (np.arange(n) + 0.5) * PROFILE_RES_M
    base = np.zeros(n, np.float32)
    amp = np.zeros(n, np.float32)
    mat = np.zeros(n, np.float32)
    for x0, x1, kind in site.stripes:
        sel = (xs >= mat_left + x0) & (xs < mat_left + x1)
        b, a = look.surfaces[kind]
        # each stripe varies a little in level across (worn wheel paths, ageing)
        base[sel] = b
        amp[sel] = a
        if kind == "mat":
            mat[sel] = 1.0
    # worn wheel paths on the old lanes: slightly different emissivity / polish
    wheel = 0.0 * xs
    for x0, x1, kind in site.stripes:
        if kind in ("concrete", "asphalt") and x1 - x0 > 2.5:
            for off in (0.9, x1 - x0 - 0.9):
                c = mat_left + x0 + off
                wheel += np.exp(-(((xs - c) / 0.35) ** 2))
    base += (-4.0 if look is DAY else -1.5) * wheel.astype(np.float32)
    # a real mat edge is a rounded taper a few centimetres wide; the old lane's cut edge sharper
    k = np.exp(-0.5 * (np.arange(-8, 9) * PROFILE_RES_M / 0.02) ** 2)
    k /= k.sum()
    base = np.convolve(base, k, mode="same").astype(np.float32)
    amp = np.convolve(amp, k, mode="same").astype(np.float32)
    mat = np.convolve(mat, k, mode="same").astype(np.float32)
    prof = np.stack([base, amp, mat], axis=-1)[None, :, :]
    return np.ascontiguousarray(prof, dtype=np.float32)


def _draw_crack(img, rng, x0, y0, length_px, intensity, thickness=1):
    pts = [(x0, y0)]
    ang = rng.uniform(0, 2 * np.pi)
    for _ in range(int(length_px / 6) + 1):
        ang += rng.normal(0, 0.5)
        x, y = pts[-1]
        pts.append((x + 6 * math.cos(ang), y + 6 * math.sin(ang)))
    arr = np.round(np.array(pts) * 4).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(img, [arr], False, float(intensity), thickness, cv2.LINE_8, shift=2)


def _build_macro(site: Site, look: Look, mat_left: float, lane_width: float, y0, y1, x0, x1, rng):
    res = MACRO_RES_M
    cols = int(round((x1 - x0) / res))
    rows = int(round((y1 - y0) / res))
    pav = np.zeros((rows, cols), np.float32)
    matd = np.zeros((rows, cols), np.float32)

    def col(xw):
        return (xw - x0) / res

    def row(yw):
        return (yw - y0) / res

    kinds: dict[str, list[tuple[float, float]]] = {}
    for a, b, kind in site.stripes:
        kinds.setdefault(kind, []).append((mat_left + a, mat_left + b))

    # broad mottling everywhere off the mat (weathering, moisture, shade from sun angle)
    pav += smooth_noise((rows, cols), rng, 40.0) * (look.patch * 0.35)
    pav += smooth_noise((rows, cols), rng, 8.0) * (look.patch * 0.2)
    # grass/gravel: strong clumpy texture
    clump = smooth_noise((rows, cols), rng, 5.0) * (look.surfaces["grass"][1] * 0.6)
    for kind in ("grass", "gravel"):
        for a, b in kinds.get(kind, []):
            c0, c1 = int(max(0, col(a))), int(min(cols, col(b)))
            if c1 > c0:
                pav[:, c0:c1] += clump[:, c0:c1]

    # concrete slab joints (transverse, optionally skewed) and longitudinal joints
    for a, b in kinds.get("concrete", []):
        c0, c1 = col(a), col(b)
        if site.transverse_joints_m > 0:
            spacing = site.transverse_joints_m
            y = y0 + rng.uniform(0, spacing)
            while y < y1:
                r0 = row(y)
                r1 = row(y + site.joint_skew * (b - a))
                p0 = (int(c0 * 4), int(r0 * 4))
                p1 = (int(c1 * 4), int(r1 * 4))
                cv2.line(pav, p0, p1, float(look.joint) * 0.6, 1, cv2.LINE_8, shift=2)
                y += spacing * rng.uniform(0.97, 1.03)
        for xe in (a, b):
            cv2.line(
                pav,
                (int(col(xe) * 4), 0),
                (int(col(xe) * 4), rows * 4),
                float(look.joint) * 0.5,
                1,
                cv2.LINE_8,
                shift=2,
            )

    # cracks and patches on old pavement
    old_areas = kinds.get("asphalt", []) + kinds.get("concrete", []) + kinds.get("shoulder", [])
    for a, b in old_areas:
        area = (b - a) * (y1 - y0)
        for _ in range(int(area / 100.0 * site.patch_density)):
            w = rng.uniform(0.6, min(3.0, b - a))
            h = rng.uniform(0.8, 6.0)
            xa = rng.uniform(a, max(a, b - w))
            ya = rng.uniform(y0, y1)
            val = look.patch * rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 1.0)
            p0 = (int(col(xa)), int(row(ya)))
            p1 = (int(col(xa + w)), int(row(ya + h)))
            cv2.rectangle(pav, p0, p1, float(val), -1)
            cv2.rectangle(pav, p0, p1, float(look.joint * 0.5), 1)  # the sawn patch outline
        for _ in range(int(area / 100.0 * site.crack_density)):
            xa = rng.uniform(a, b)
            ya = rng.uniform(y0, y1)
            _draw_crack(pav, rng, col(xa), row(ya), rng.uniform(10, 80), look.crack)
        for _ in range(int(area / 100.0 * 0.3)):  # oil and water stains
            cx, cy = int(col(rng.uniform(a, b))), int(row(rng.uniform(y0, y1)))
            axes = (int(rng.uniform(4, 18)), int(rng.uniform(6, 30)))
            cv2.ellipse(pav, (cx, cy), axes, rng.uniform(0, 180), 0, 360, float(look.stain), -1)

    # dashed paint: 3.05 m dashes, 9.14 m gaps (US interstate), 0.15 m wide
    for xl in site.dashed_lines:
        xa = mat_left + xl
        y = y0 + rng.uniform(0, 12.19)
        while y < y1:
            cv2.rectangle(
                pav,
                (int(col(xa - 0.075)), int(row(y))),
                (int(col(xa + 0.075)), int(row(y + 3.05))),
                float(look.paint),
                -1,
            )
            y += 12.19
    # continuous paint lines, worn: their brightness varies along the line, with small gaps
    for xl in site.solid_lines:
        xa = mat_left + xl
        c0, c1 = int(round(col(xa - 0.075))), int(round(col(xa + 0.075)))
        if c1 <= c0 or c0 < 0 or c1 > cols:
            continue
        wear = smooth_noise((rows, 1), rng, 6.0)[:, 0]
        level = look.paint * np.clip(0.75 + 0.35 * wear, 0.0, 1.2)
        pav[:, c0:c1] += level[:, None].astype(np.float32)
    # rumble strip: grooves every 0.3 m
    if site.rumble_x:
        xa, xb = mat_left + site.rumble_x[0], mat_left + site.rumble_x[1]
        y = y0
        while y < y1:
            cv2.rectangle(
                pav,
                (int(col(xa)), int(row(y))),
                (int(col(xb)), int(row(y + 0.15))),
                float(look.joint * 0.4),
                -1,
            )
            y += 0.3

    # the mat: thermal mottling, longitudinal streaks from the screed, cold spots at truck changes
    matd += smooth_noise((rows, cols), rng, 30.0) * look.mat_mottle
    matd += smooth_noise((rows, cols), rng, 6.0) * (look.mat_mottle * 0.35)
    streak = fractal_1d(cols, rng, octaves=5, base=24).astype(np.float32)
    matd += streak[None, :] * (look.mat_mottle * 0.5)
    y = y0 + rng.uniform(10, 40)
    ma, mb = mat_left, mat_left + lane_width
    while y < y1:
        cx = int(col(rng.uniform(ma + 0.5, mb - 0.5)))
        cy = int(row(y))
        axes = (int(rng.uniform(8, 25)), int(rng.uniform(20, 70)))
        cv2.ellipse(
            matd, (cx, cy), axes, rng.uniform(-10, 10), 0, 360, float(look.mat_cold_spot), -1
        )
        y += rng.uniform(35, 70)
    matd = np.asarray(cv2.GaussianBlur(matd, (0, 0), 3.0), np.float32)
    # the tapered edge of the mat is thinner and cools faster, unevenly along the edge
    xcol = x0 + (np.arange(cols) + 0.5) * res
    dist_edge = np.minimum(np.abs(xcol - ma), np.abs(xcol - mb))
    zone = np.exp(-dist_edge / 0.12).astype(np.float32)[None, :]
    edge_noise = smooth_noise((rows, cols), rng, 1.5) * 0.6 + smooth_noise((rows, cols), rng, 5.0)
    matd += zone * (look.mat_edge_cooling * (1.0 + 0.5 * edge_noise))
    pav = np.asarray(cv2.GaussianBlur(pav, (0, 0), 0.6), np.float32)
    return np.ascontiguousarray(np.dstack([pav, matd]), dtype=np.float32)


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

    # skyline: tree crowns in groups (woods, hedgerows) with gaps (fields); the road corridor
    # ahead and behind stays open, the trees getting lower towards it (perspective)
    cover = fractal_1d(width, rng, octaves=4, base=20)
    threshold = np.quantile(cover, 1.0 - site.tree_cover)
    px_per_m = width / (2 * np.pi * r)
    tree_h = np.zeros(width)
    lo, hi = site.tree_height_m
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
    corridor = math.atan2(12.0, r)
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
