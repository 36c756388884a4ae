"""The street scene renderer: ray-cast ground with kerbs, objects, sky and a visible-light sensor."""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np

from app.core.camera import CameraModel
from app.core.simulate.city.paint import _bounding_spheres, _clip_near, _paint
from app.core.simulate.city.spec import (
    CRACK_RES_M,
    FACADE_RES_M,
    FAR_M,
    GRAIN_RES_M,
    KERB_M,
    MAP_RES_M,
    NEAR_M,
)
from app.core.simulate.city.world import CityWorld, Solid
from app.core.simulate.render import Pose, camera_rotation


class CityRenderer:
    def __init__(
        self, camera: CameraModel, world: CityWorld, height_m: float, tilt_deg: float, seed: int
    ):
        self.camera = camera
        self.world = world
        self.height_m = height_m
        self.tilt_deg = tilt_deg
        w, h = camera.image_width, camera.image_height
        self.width, self.height = w, h
        uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        kinv = np.linalg.inv(camera.camera_matrix)
        rays = np.stack([uu.ravel(), vv.ravel(), np.ones(w * h)]).T @ kinv.T
        self._rays = np.ascontiguousarray(rays.T, dtype=np.float32)
        # rows that can see the ground (with a margin for pitch and roll)
        horizon = camera.cy - camera.fy * math.tan(math.radians(tilt_deg))
        self.g0 = max(0, int(horizon - 0.06 * h))
        self.sky_rows = min(h, int(horizon + 0.06 * h) + 1)
        # per-row texture levels from the nominal footprint (geometric mean of across/along)
        v = np.arange(h) + 0.5
        ang = np.arctan((v - camera.cy) / camera.fy) + math.radians(tilt_deg)
        dist = np.where(ang > 1e-3, height_m / np.tan(np.maximum(ang, 1e-3)), FAR_M)
        across = dist / camera.fx
        along = dist**2 / (camera.fy * height_m)
        self._foot = np.sqrt(across * np.minimum(along, 50 * across)).astype(np.float64)
        self._dist = dist
        rng = np.random.default_rng([seed, 5151])
        self._fpn = (rng.standard_normal((h, w)) * 0.5).astype(np.float32)
        self._noise = np.empty((h, w), np.float32)
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        r2 = ((xx - w / 2) / (w / 2)) ** 2 + ((yy - h / 2) / (w / 2)) ** 2
        self._vignette = (1.0 - 0.12 * r2).astype(np.float32)
        self._phase = rng.uniform(0, 2 * math.pi, 2)
        self._headlight = self._headlight_map() if world.look.headlights > 0 else None
        self._bounds = _bounding_spheres(world.solids)
        self._raster_bands = self._bands(MAP_RES_M, len(world.raster) - 1)
        self._grain_bands = self._bands(GRAIN_RES_M, len(world.grain) - 1)
        self._crack_bands = self._bands(CRACK_RES_M, len(world.cracks) - 1)

    def _bands(self, res: float, max_level: int):
        """Row bands [r0, r1) of equal level and the per-row share of the next level."""
        lam = np.log2(np.maximum(self._foot, res) / res)
        lvl = np.clip(np.floor(lam), 0, max_level).astype(int)
        wgt = np.clip(lam - lvl, 0.0, 1.0)
        wgt[lvl >= max_level] = 0.0
        out = []
        r = self.g0
        while r < self.height:
            r1 = r + 1
            while r1 < self.height and lvl[r1] == lvl[r]:
                r1 += 1
            out.append((r, r1, int(lvl[r]), wgt[r:r1].astype(np.float32)[:, None]))
            r = r1
        return out

    def _headlight_map(self) -> np.ndarray:
        gx, gy, t = self._ground(Pose(0.0, 0.0, 0.0), self.height_m)[:3]
        lat = np.abs(gx)
        ahead = gy
        beam = np.exp(-((lat / (0.28 * np.maximum(ahead, 0.1) + 1.2)) ** 2))
        fall = np.clip(ahead / 5.0, 0, 1) ** 2 * np.minimum(
            1.0, (14.0 / np.maximum(ahead, 1.0)) ** 2
        )
        return (beam * fall * (t < FAR_M)).astype(np.float32)

    def _ground(self, pose: Pose, z_plane: float, d: np.ndarray | None = None):
        if d is None:
            rot = camera_rotation(
                pose.heading_deg, self.tilt_deg + pose.pitch_jitter_deg, pose.roll_jitter_deg
            )
            d = rot.astype(np.float32) @ self._rays[:, self.g0 * self.width :]
        dz = d[2]
        down = dz < -1e-6
        t = np.where(down, z_plane / np.where(down, -dz, 1.0), np.float32(FAR_M))
        t = np.minimum(t, FAR_M).astype(np.float32)
        shape = (self.height - self.g0, self.width)
        gx = (pose.x_m + t * d[0]).reshape(shape)
        gy = (pose.y_m + t * d[1]).reshape(shape)
        return gx, gy, t.reshape(shape), d

    def _sample_raster(
        self,
        levels,
        gx,
        gy,
        res,
        x0,
        y0,
        bands,
        interp=cv2.INTER_LINEAR,
        border=cv2.BORDER_REPLICATE,
    ):
        out = None
        for r0, r1, lv, wgt in bands:
            a, b = r0 - self.g0, r1 - self.g0
            xs, ys = gx[a:b], gy[a:b]
            vals = []
            for k in (lv, lv + 1) if lv + 1 < len(levels) and np.any(wgt > 0) else (lv,):
                rl = res * 2**k
                mx = ((xs - x0) * (1.0 / rl) - 0.5).astype(np.float32)
                my = ((ys - y0) * (1.0 / rl) - 0.5).astype(np.float32)
                vals.append(
                    cv2.remap(levels[k], mx, my, interp, borderMode=border).astype(np.float32)
                )
            v = (
                vals[0]
                if len(vals) == 1
                else vals[0] + (wgt[..., None] if vals[0].ndim == 3 else wgt) * (vals[1] - vals[0])
            )
            if out is None:
                out = np.empty((self.height - self.g0,) + v.shape[1:], np.float32)
            out[a:b] = v
        return out

    def _sample_tile(self, levels, gx, gy, res, bands, angle_deg=0.0, offset=(0.0, 0.0)):
        size = levels[0].shape[0]
        ca, sa = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
        out = np.zeros(gx.shape, np.float32)
        if angle_deg:
            u_all = ca * gx - sa * gy + np.float32(offset[0])
            v_all = sa * gx + ca * gy + np.float32(offset[1])
        else:
            u_all, v_all = gx, gy
        for r0, r1, lv, wgt in bands:
            a, b = r0 - self.g0, r1 - self.g0
            vals = []
            for k in (lv, lv + 1) if lv + 1 < len(levels) else (lv,):
                n = levels[k].shape[0]
                rl = res * size / n
                period = n * rl
                # whole periods off, so that nearly all coordinates are inside the tile
                ub, vb = u_all[a:b], v_all[a:b]
                su = math.floor(float(ub.min()) / period) * period
                sv = math.floor(float(vb.min()) / period) * period
                u = (ub - np.float32(su)) * np.float32(1.0 / rl) - np.float32(0.5)
                v = (vb - np.float32(sv)) * np.float32(1.0 / rl) - np.float32(0.5)
                vals.append(
                    cv2.remap(levels[k], u, v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
                )
            out[a:b] = vals[0] if len(vals) == 1 else vals[0] + wgt * (vals[1] - vals[0])
        return out

    def render(self, pose: Pose, t_s: float, movers: list[Solid]) -> np.ndarray:
        img = np.empty((self.height, self.width), np.float32)
        value, t0 = self._shade_ground(pose)
        img[self.g0 :] = value
        rot = self._draw_sky(img, pose, t0)
        self._draw_solids(img, pose, rot, movers)
        return img

    def _shade_ground(self, pose: Pose) -> tuple[np.ndarray, np.ndarray]:
        """The ground's grey values below the horizon row, and the ground distances."""
        world = self.world
        look = world.look
        gx0, gy0, t0, d = self._ground(pose, self.height_m)
        gx1, gy1, _t1, _ = self._ground(pose, self.height_m - KERB_M, d)
        zone_map = world.zone
        zx = lambda x: ((x - world.x0) / MAP_RES_M - 0.5).astype(np.float32)  # noqa: E731
        zy = lambda y: ((y - world.y0) / MAP_RES_M - 0.5).astype(np.float32)  # noqa: E731
        z1 = np.asarray(
            cv2.remap(
                zone_map, zx(gx1), zy(gy1), cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE
            ),
            np.uint8,
        )
        z0 = np.asarray(
            cv2.remap(
                zone_map, zx(gx0), zy(gy0), cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE
            ),
            np.uint8,
        )
        top = (z1 & 3) == 2
        kerb = (~top) & ((z0 & 3) == 2)
        gx = np.where(top, gx1, gx0)
        gy = np.where(top, gy1, gy0)
        ras = self._sample_raster(
            world.raster, gx, gy, MAP_RES_M, world.x0, world.y0, self._raster_bands
        )
        albedo = ras[..., 0]
        amp = ras[..., 1] * 0.01
        sunlit = ras[..., 2] * (1.0 / 255.0)
        street = ras[..., 3] * (1.0 / 150.0)
        grain = self._sample_tile(world.grain, gx, gy, GRAIN_RES_M, self._grain_bands)
        crack = self._sample_tile(
            world.cracks, gx, gy, CRACK_RES_M, self._crack_bands, 23.0, (11.0, 5.0)
        )
        road = (z0 & 3) == 1
        value = albedo + amp * look.grain * grain
        # cracks on the road (by the road's surface kind)
        share = (z0 >> 2).astype(np.float32) * np.float32(-look.crack / 63.0)
        value += share * crack
        # paint, on the road pixels only
        gxu = np.abs(np.diff(gx, axis=1, append=gx[:, -1:]))
        gxv = np.abs(np.diff(gx, axis=0, append=gx[-1:]))
        gyu = np.abs(np.diff(gy, axis=1, append=gy[:, -1:]))
        gyv = np.abs(np.diff(gy, axis=0, append=gy[-1:]))
        idx = np.flatnonzero(road)
        fx = np.clip((gxu + gxv).ravel()[idx], 0.004, 2.0)
        fy = np.clip((gyu + gyv).ravel()[idx], 0.004, 2.0)
        rx, ry = gx.ravel()[idx], gy.ravel()[idx]
        paint = np.zeros(idx.size, np.float32)
        for rd in world.roads:
            paint = np.maximum(paint, _paint(rd, rx, ry, fx, fy))
        flat = value.ravel()
        flat[idx] += paint * (look.marking - flat[idx])
        value = np.where(kerb, np.float32(look.kerb), value)
        light = look.ambient + look.sun * sunlit + street
        if self._headlight is not None:
            light = light + look.headlights * self._headlight
        value *= light
        # haze
        haze = 1.0 - np.exp(-t0 / 900.0)
        value += haze * (look.sky_horizon - value)
        return value, t0

    def _draw_sky(self, img: np.ndarray, pose: Pose, t0: np.ndarray) -> np.ndarray:
        """The sky at infinity where no ground is met; returns the camera rotation."""
        world = self.world
        rows = self.sky_rows
        rot = camera_rotation(
            pose.heading_deg, self.tilt_deg + pose.pitch_jitter_deg, pose.roll_jitter_deg
        )
        ds = rot.astype(np.float32) @ self._rays[:, : rows * self.width]
        az = np.arctan2(ds[0], ds[1])
        el = np.arctan2(ds[2], np.hypot(ds[0], ds[1]))
        sky = world.sky
        mx = (np.mod(az, 2 * np.pi) * (sky.shape[1] / (2 * np.pi))).astype(np.float32)
        my = np.clip((world.sky_el0 - el) / world.sky_res - 0.5, 0, sky.shape[0] - 1).astype(
            np.float32
        )
        skyv = cv2.remap(
            sky,
            mx.reshape(rows, -1),
            my.reshape(rows, -1),
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_WRAP,
        )
        sel = np.ones((rows, self.width), bool)
        sel[self.g0 :] = t0[: rows - self.g0] >= FAR_M * 0.999
        np.copyto(img[:rows], skyv, where=sel)
        return rot

    # ------------------------------------------------------------------ objects
    def _draw_solids(self, img, pose: Pose, rot: np.ndarray, movers: list[Solid]) -> None:
        cam = np.array([pose.x_m, pose.y_m, self.height_m])
        k = self.camera.camera_matrix
        items = self._visible_solids(pose, cam, rot, k, movers)
        order, quads = self._faces(items, cam)
        self._draw_faces(img, order, quads, cam, rot, k)

    def _visible_solids(self, pose: Pose, cam, rot, k, movers: list[Solid]):
        """The solids in view, far to near: (distance, solid)."""
        world = self.world
        solids = list(world.solids) + list(movers)
        centres, radii = self._bounds
        if movers:
            mc, mr = _bounding_spheres(list(movers))
            centres, radii = np.vstack([centres, mc]), np.concatenate([radii, mr])
        q = (centres - cam) @ rot  # camera coordinates of the bounding spheres
        slack = radii * 1.5
        tan_u = (self.width / 2 + 2) / k[0, 0]
        tan_v = (self.height / 2 + 2) / k[1, 1]
        seen = (
            (q[:, 2] > -radii)
            & (np.abs(q[:, 0]) < q[:, 2] * tan_u + slack)
            & (np.abs(q[:, 1]) < q[:, 2] * tan_v + slack)
            & (radii * k[0, 0] > 0.3 * np.maximum(q[:, 2], 1e-3))  # at least a third of a pixel
            & (q[:, 2] < 320.0)
        )
        items = []
        for j in np.flatnonzero(seen):
            sd = solids[j]
            if sd.kind == "tree" and q[j, 2] < sd.radius + NEAR_M:
                continue
            items.append((sd.nearest_distance(pose.x_m, pose.y_m), sd))
        items.sort(key=lambda it: (-it[0], it[1].layer))
        return items

    def _faces(self, items, cam):
        """Every visible face, far to near: (kind, solid, value or texture, shade) and the
        faces' corners (4, 3)."""
        world = self.world
        look = world.look
        sun = world.sun_dir
        lit = 0.25 if look.headlights > 0 else 0.0
        # every visible face, far to near: (kind, corners (4, 3), value or texture, shade)
        order: list[tuple[str, Solid, Any, float]] = []
        quads: list[list[tuple[float, float, float]]] = []
        for _dist, sd in items:
            if sd.kind == "tree":
                order.append(("tree", sd, None, 0.0))
                continue
            xs, ys = (sd.x0, sd.x1), (sd.y0, sd.y1)
            faces = []
            # vertical faces whose outside the camera is on
            if cam[0] < sd.x0:
                faces.append(((sd.x0, sd.y1), (sd.x0, sd.y0), (-1.0, 0.0), 0))
            if cam[0] > sd.x1:
                faces.append(((sd.x1, sd.y0), (sd.x1, sd.y1), (1.0, 0.0), 0))
            if cam[1] < sd.y0:
                faces.append(((sd.x0, sd.y0), (sd.x1, sd.y0), (0.0, -1.0), 1))
            if cam[1] > sd.y1:
                faces.append(((sd.x1, sd.y1), (sd.x0, sd.y1), (0.0, 1.0), 1))
            for (ax, ay), (bx, by), normal, which in faces:
                shade = (
                    look.ambient
                    + look.sun * max(0.0, normal[0] * sun[0] + normal[1] * sun[1]) * 1.3
                    + lit
                )
                quads.append([(ax, ay, sd.z1), (bx, by, sd.z1), (bx, by, sd.z0), (ax, ay, sd.z0)])
                if sd.textures is not None:
                    order.append(("tex", sd, sd.textures[which], shade))
                else:
                    order.append(("flat", sd, sd.value * shade, 0.0))
            if cam[2] > sd.z1:
                quads.append(
                    [
                        (xs[0], ys[0], sd.z1),
                        (xs[1], ys[0], sd.z1),
                        (xs[1], ys[1], sd.z1),
                        (xs[0], ys[1], sd.z1),
                    ]
                )
                value = (sd.value if sd.textures is None else look.building[0] * 0.8) * (
                    look.ambient + look.sun * sun[2] * 1.2
                )
                order.append(("flat", sd, value, 0.0))
        return order, quads

    def _draw_faces(self, img, order, quads, cam, rot, k) -> None:
        """Draw the faces (and trees) in order: flat, textured or a tree sprite."""
        if quads:
            corners_all = np.asarray(quads, float)  # (F, 4, 3)
            q_all = (corners_all - cam) @ rot  # camera coordinates
            z = q_all[..., 2]
            inside = z.min(axis=1) >= NEAR_M
            zs = np.where(z > 1e-6, z, 1.0)
            uv_all = q_all[..., :2] / zs[..., None] * [k[0, 0], k[1, 1]] + [k[0, 2], k[1, 2]]
        face = 0
        for kind, sd, what, shade in order:
            if kind == "tree":
                self._draw_tree(img, sd, cam, rot, k)
                continue
            fi = face
            face += 1
            if inside[fi]:
                got = self._box(uv_all[fi])
                q = q_all[fi]
            else:
                got = self._polygon(corners_all[fi], cam, rot, k)
                if got is not None:
                    q = got[2]
                    got = (got[0], got[1])
            if got is None:
                continue
            uv, box = got
            if kind == "flat":
                self._blend(img, uv, box, float(what))
            else:
                self._draw_textured(img, corners_all[fi], what, shade, cam, rot, k, uv, box, q)

    def _box(self, uv: np.ndarray):
        """(uv, pixel box) of a polygon in front of the camera, None when off-screen."""
        lo = np.floor(uv.min(axis=0)).astype(int) - 1
        hi = np.ceil(uv.max(axis=0)).astype(int) + 2
        x0, y0 = max(0, int(lo[0])), max(0, int(lo[1]))
        x1, y1 = min(self.width, int(hi[0])), min(self.height, int(hi[1]))
        if x1 <= x0 or y1 <= y0:
            return None
        return np.clip(uv, -3e4, 3e4), (x0, y0, x1, y1)

    def _blend(self, img, uv, box, value) -> None:
        x0, y0, x1, y1 = box
        mask = self._mask(uv, box)
        sub = img[y0:y1, x0:x1]
        sub += mask * (value - sub)

    def _polygon(self, corners, cam, rot, k):
        q = (corners - cam) @ rot  # camera coordinates
        q = _clip_near(q)
        if len(q) < 3:
            return None
        uv = (q[:, :2] / q[:, 2:3]) * [k[0, 0], k[1, 1]] + [k[0, 2], k[1, 2]]
        lo = np.floor(uv.min(axis=0)).astype(int) - 1
        hi = np.ceil(uv.max(axis=0)).astype(int) + 2
        x0, y0 = max(0, lo[0]), max(0, lo[1])
        x1, y1 = min(self.width, hi[0]), min(self.height, hi[1])
        if x1 <= x0 or y1 <= y0:
            return None
        uv = np.clip(uv, -3e4, 3e4)
        return uv, (x0, y0, x1, y1), q

    def _mask(self, uv, box):
        x0, y0, x1, y1 = box
        mask = np.zeros((y1 - y0, x1 - x0), np.float32)
        pts = np.round((uv - [x0, y0]) * 16).astype(np.int32)
        cv2.fillConvexPoly(mask, pts, 1.0, cv2.LINE_AA, 4)
        return mask

    def _draw_textured(self, img, corners, pyramid, shade, cam, rot, k, uv, box, q):
        x0, y0, x1, y1 = box
        depth = float(np.mean(q[:, 2]))
        lvl = int(
            np.clip(
                math.floor(math.log2(max(1.0, depth / (k[0, 0] * FACADE_RES_M)))),
                0,
                len(pyramid) - 1,
            )
        )
        tex = pyramid[lvl]
        a = corners[0]  # top-left of the texture
        u_axis = corners[1] - corners[0]  # a new array (corners stays as it is)
        width_m = float(np.linalg.norm(u_axis))
        u_axis /= max(width_m, 1e-9)
        th, tw = tex.shape
        ru = width_m / tw
        rv = (corners[0, 2] - corners[3, 2]) / th
        basis = np.column_stack(
            [ru * u_axis, [0.0, 0.0, -rv], a - cam + 0.5 * ru * u_axis + [0.0, 0.0, -0.5 * rv]]
        )
        m = k @ rot.T @ basis
        shift = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]])
        warped = cv2.warpPerspective(
            tex,
            shift @ m,
            (x1 - x0, y1 - y0),
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REPLICATE,
        ).astype(np.float32)
        mask = self._mask(uv, box)
        sub = img[y0:y1, x0:x1]
        sub += mask * (warped * shade - sub)

    def _draw_tree(self, img, sd: Solid, cam, rot, k):
        q = (np.array(sd.centre) - cam) @ rot
        if q[2] < NEAR_M + sd.radius:
            return
        u = k[0, 0] * q[0] / q[2] + k[0, 2]
        v = k[1, 1] * q[1] / q[2] + k[1, 2]
        r_px = k[0, 0] * sd.radius / q[2]
        size = int(math.ceil(2 * r_px)) + 2
        x0, y0 = int(math.floor(u - size / 2)), int(math.floor(v - size / 2))
        if x0 >= self.width or y0 >= self.height or x0 + size <= 0 or y0 + size <= 0 or size < 2:
            return
        value, alpha = self.world.sprites[sd.sprite]
        interp = cv2.INTER_AREA if size < value.shape[0] else cv2.INTER_LINEAR
        val = cv2.resize(value, (size, size), interpolation=interp)
        alp = cv2.resize(alpha, (size, size), interpolation=interp)
        shade = self.world.look.ambient + self.world.look.sun * 0.8
        if self.world.look.headlights > 0:
            shade += 0.25
        ax, ay = max(0, x0), max(0, y0)
        bx, by = min(self.width, x0 + size), min(self.height, y0 + size)
        sub = img[ay:by, ax:bx]
        a = alp[ay - y0 : by - y0, ax - x0 : bx - x0]
        sub += a * (val[ay - y0 : by - y0, ax - x0 : bx - x0] * shade - sub)

    # ------------------------------------------------------------------ sensor
    def sensor(self, img: np.ndarray, t_s: float, noise_sigma: float) -> np.ndarray:
        img = cv2.GaussianBlur(img, (3, 3), 0.7)
        img *= self._vignette
        drift = 1.0 + self.world.look.exposure_drift * math.sin(
            2 * math.pi * t_s / 23.0 + self._phase[0]
        )
        mean = float(img[::8, ::8].mean())
        gain = drift * (115.0 / max(mean, 1.0)) ** 0.25
        cv2.randn(self._noise, np.zeros(1), np.full(1, float(noise_sigma)))
        out = img * gain + self._fpn + self._noise
        return np.clip(out, 0, 255).astype(np.uint8)
