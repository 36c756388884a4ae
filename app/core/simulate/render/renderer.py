"""The roller scene renderer: ray-cast ground, background, poles, boxes and the infrared sensor model."""

from __future__ import annotations

import math

import cv2
import numpy as np

from app.core.camera import CameraModel
from app.core.simulate import textures as tx
from app.core.simulate.render.bands import _blend_rows, _grain_bands, _layer_bands, _sample_grain
from app.core.simulate.render.projection import FAR_M, Box, Pose, camera_rotation, project_world
from app.core.simulate.textures import World


class Renderer:
    """Renders frames of one world through one camera.

    Not thread-safe (it reuses its buffers): give each thread its own Scenario/Renderer.
    """

    def __init__(
        self,
        camera: CameraModel,
        world: World,
        height_m: float,
        tilt_deg: float,
        seed: int = 0,
        blur_sigma_px: float = 0.6,
    ) -> None:
        self.camera = camera
        self.world = world
        self.height_m = float(height_m)
        self.tilt_deg = float(tilt_deg)
        self.blur_sigma_px = blur_sigma_px
        w, h = camera.image_width, camera.image_height
        self.width, self.height = w, h
        uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        raw = np.stack([uu.ravel(), vv.ravel()], axis=1)
        und = camera.undistort_points(raw)
        kinv = np.linalg.inv(camera.camera_matrix)
        rays = np.hstack([und, np.ones((len(und), 1))]) @ kinv.T
        self._rays = np.ascontiguousarray(rays.T, dtype=np.float32)  # 3 x N camera rays
        rng = np.random.default_rng([seed, 4242])
        look = world.look
        # fixed-pattern noise: column stripes plus per-pixel offsets (microbolometer)
        fpn = rng.standard_normal((h, w)) * 0.7 + rng.standard_normal((1, w)) * 0.7
        self._fpn = (fpn * look.fixed_pattern).astype(np.float32)
        self._noise = np.empty((h, w), np.float32)
        self._zeros = np.zeros((h, w), np.float32)
        self._mask = np.zeros((h, w), np.float32)
        self._agc = rng.uniform(0, 2 * np.pi, 3)
        # AGC reference: the statistics of the nominal first view (set by the first frame
        # rendered through set_agc_reference or sensor)
        self._agc_ref: tuple[float, float] | None = None
        # slight radial fall-off of the optics (a few per cent at the corners)
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        r2 = ((xx - w / 2) / (w / 2)) ** 2 + ((yy - h / 2) / (h / 2)) ** 2
        self._vignette = (1.0 - 0.025 * r2).astype(np.float32)
        self._setup_bands()

    # ------------------------------------------------------------------ geometry
    def rays_world(self, pose: Pose) -> np.ndarray:
        rot = camera_rotation(
            pose.heading_deg, self.tilt_deg + pose.pitch_jitter_deg, pose.roll_jitter_deg
        ).astype(np.float32)
        return rot @ self._rays

    def ground_xy(self, pose: Pose) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Ground point of every pixel: X, Y (H x W), the ray parameter t and the ray z."""
        d = self.rays_world(pose)
        dz = d[2]
        down = dz < -1e-5
        t = np.where(down, self.height_m / np.where(down, -dz, 1.0), np.float32(np.inf))
        t = np.minimum(t, FAR_M).astype(np.float32)
        gx = (pose.x_m + t * d[0]).astype(np.float32)
        gy = (pose.y_m + t * d[1]).astype(np.float32)
        shape = (self.height, self.width)
        return gx.reshape(shape), gy.reshape(shape), t.reshape(shape), d

    def _setup_bands(self) -> None:
        """Rows grouped by texture level, from the footprint of a pixel at the nominal pose."""
        gx, gy, t, _ = self.ground_xy(Pose(0.0, 0.0, 0.0))
        c = self.width // 2
        fx = np.abs(gx[:, c + 1] - gx[:, c]).astype(np.float64)
        fy = np.abs(np.gradient(gy[:, c].astype(np.float64)))
        dist = t[:, c] * np.linalg.norm(
            self._rays.reshape(3, self.height, self.width)[:, :, c], axis=0
        )
        ground = t[:, c] < FAR_M * 0.99
        self.first_ground_row = int(np.argmax(ground)) if np.any(ground) else self.height
        world = self.world

        fx = np.minimum(fx, 50.0)
        fy = np.minimum(fy, 400.0)
        # raggedness (about a centimetre) matters only where a pixel is a few centimetres wide
        near = ground & (fx < 0.04)
        self.ragged_bands = _layer_bands(
            world, "ragged", tx.RAGGED_RES_M, fx, fy, near, 0, 14, blend=False
        )
        self._rag_row0 = int(np.argmax(near)) if np.any(near) else self.height
        self.profile_bands = _layer_bands(world, "profile", tx.PROFILE_RES_M, fx, fy, ground, 12, 0)
        self.macro_bands = _layer_bands(
            world, "macro", tx.MACRO_RES_M, fx, fy, ground, 8, 7, blend_below_m=1.0
        )
        self.grain_a_bands = _grain_bands(world, fx, fy, ground)
        # the mat's far end (where the paver is): blurred over a pixel's footprint along
        self._end_blur = np.maximum(0.05, fy).astype(np.float32)[:, None]
        # haze per row, towards the horizon radiance
        look = world.look
        self._haze = (1.0 - np.exp(-np.minimum(dist, FAR_M) / look.haze_m)).astype(np.float32)[
            :, None
        ]
        # rows that may see the background: sky rows, ground beyond ~half the cylinder radius,
        # with a margin for vibration and heading
        far_rows = np.nonzero(t[:, c] > 0.3 * world.site.cylinder_radius_m)[0]
        last = int(far_rows.max()) + 1 if far_rows.size else 0
        self.sky_rows = min(self.height, last + int(0.06 * self.height))

    def set_agc_reference(self, pose: Pose) -> None:
        """Fix the AGC's reference statistics from the view at `pose` (frame 0's)."""
        img = self.render_radiance(pose)
        if self.blur_sigma_px > 0:
            img = cv2.GaussianBlur(img, (3, 3), self.blur_sigma_px)
        sub = (img * self._vignette)[::8, ::8]
        self._agc_ref = (float(sub.mean()), float(sub.std()) + 1e-3)

    # ------------------------------------------------------------------ rendering
    def render_radiance(
        self, pose: Pose, t_s: float = 0.0, boxes: tuple[Box, ...] = (), mat_end_y: float = 1e9
    ) -> np.ndarray:
        """The scene in display counts (float32, before the optics and the sensor)."""
        world = self.world
        look = world.look
        gx, gy, tt, d = self.ground_xy(pose)
        img = np.empty((self.height, self.width), np.float32)
        mat_b, mat_a = look.surfaces["mat"]
        mil_b, mil_a = look.surfaces["milled"]
        px0 = tx.PROFILE_X0_M
        ry0 = world.y_range_m[0]
        x_mid = world.mat_left_x_m + 0.5 * world.lane_width_m
        mx0, my0 = world.x_range_m[0], world.y_range_m[0]
        g0 = self.first_ground_row
        X, Y = gx[g0:], gy[g0:]
        # ragged edges and lines: a small lateral offset along y, left / right of the mat
        xr = X.copy()
        for b in self.ragged_bands:
            yy = gy[b.r0 : b.r1]
            rag = cv2.remap(
                b.img0,
                (yy - ry0) * (1.0 / b.res_v) - 0.5,
                self._zeros[b.r0 : b.r1],
                cv2.INTER_LINEAR,
                borderMode=cv2.BORDER_REFLECT_101,
            )
            xs = xr[b.r0 - g0 : b.r1 - g0]
            xs -= np.where(xs < x_mid, rag[..., 0], rag[..., 1])
        prof = np.empty(X.shape + (3,), np.float32)
        for b in self.profile_bands:
            prof[b.r0 - g0 : b.r1 - g0] = cv2.remap(
                b.img0,
                (xr[b.r0 - g0 : b.r1 - g0] - px0) * (1.0 / b.res_u) - 0.5,
                self._zeros[b.r0 : b.r1],
                cv2.INTER_LINEAR,
                borderMode=cv2.BORDER_REPLICATE,
            )
        mac = np.empty(X.shape + (2,), np.float32)
        for b in self.macro_bands:
            xb, yb = gx[b.r0 : b.r1], gy[b.r0 : b.r1]
            mu = (xb - mx0) * (1.0 / b.res_u) - 0.5
            mv = (yb - my0) * (1.0 / b.res_v) - 0.5
            m = cv2.remap(b.img0, mu, mv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
            if b.img1 is not None and b.weight is not None:
                m1 = cv2.remap(
                    b.img1, mu, mv * 0.5 - 0.25, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101
                )
                m = _blend_rows(m, m1, b.weight)
            mac[b.r0 - g0 : b.r1 - g0] = m
        grain = np.zeros(X.shape, np.float32)
        for gb in self.grain_a_bands:
            grain[gb.r0 - g0 : gb.r1 - g0] = _sample_grain(gb, gx[gb.r0 : gb.r1], gy[gb.r0 : gb.r1])
        base = prof[..., 0]
        amp = prof[..., 1]
        mat_prof = prof[..., 2]
        mat: np.ndarray
        if mat_end_y < 1e8:
            ends = np.clip((mat_end_y - Y) / self._end_blur[g0:] + 0.5, 0.0, 1.0)
            mat = mat_prof * ends
            gone = mat_prof - mat
            base = base - gone * (mat_b - mil_b)
            amp = amp - gone * (mat_a - mil_a)
        else:
            mat = mat_prof
        img[g0:] = base + mac[..., 0] + mat * (mac[..., 1] - mac[..., 0]) + amp * grain
        img[: self.first_ground_row] = look.sky_horizon
        # atmospheric haze towards the horizon radiance
        img += self._haze * (look.sky_horizon - img)
        # the background cylinder
        rows = self.sky_rows
        if rows > 0:
            self._background(img, pose, d, tt, rows)
        if world.poles.size:
            self._draw_poles(img, pose)
        if boxes:
            self._draw_boxes(img, pose, boxes)
        return img

    def _background(self, img, pose, d, tt, rows):
        world = self.world
        n = rows * self.width
        dx, dy, dz = d[0, :n], d[1, :n], d[2, :n]
        cxc, cyc = world.cylinder_centre
        px, py = pose.x_m - cxc, pose.y_m - cyc
        r = world.site.cylinder_radius_m
        a = dx * dx + dy * dy + 1e-12
        bb = 2.0 * (px * dx + py * dy)
        cc = px * px + py * py - r * r
        tc = (-bb + np.sqrt(np.maximum(bb * bb - 4.0 * a * cc, 0.0))) / (2.0 * a)
        qx = px + tc * dx
        qy = py + tc * dy
        eps = np.arctan(tc * dz * (1.0 / r))  # elevation seen from the cylinder's axis
        pano = world.panorama
        wp = pano.shape[1]
        # column 0 is azimuth -pi (the panorama is symmetric about the road: the corridor
        # ahead and behind sit at columns 3/4 and 1/4 either way); all columns stay in range
        mapx = ((np.arctan2(qy, qx) + np.pi) * (wp / (2 * np.pi))).astype(np.float32)
        mapy = np.clip(
            (world.pano_eps_top_rad - eps) * (1.0 / world.pano_res_rad) - 0.5, 0, pano.shape[0] - 1
        )
        bg = cv2.remap(
            pano,
            mapx.reshape(rows, self.width),
            mapy.astype(np.float32).reshape(rows, self.width),
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_WRAP,
        )
        use = (tt[:rows] >= FAR_M * 0.99) | (tt[:rows] > tc.reshape(rows, self.width))
        top = img[:rows]
        np.copyto(top, bg, where=use)

    def _blend_mask(self, img, value, bbox):
        x0, y0, x1, y1 = bbox
        x0, y0 = max(0, x0), max(0, y0)
        x1, y1 = min(self.width, x1), min(self.height, y1)
        if x1 <= x0 or y1 <= y0:
            return
        m = self._mask[y0:y1, x0:x1]
        sub = img[y0:y1, x0:x1]
        sub += m * (value - sub)
        m[:] = 0.0

    def _draw_poles(self, img, pose):
        world = self.world
        poles = world.poles
        hd = math.radians(pose.heading_deg)
        fwd = np.array([-math.sin(hd), math.cos(hd)])
        rel = poles - [pose.x_m, pose.y_m]
        ahead = rel @ fwd
        side = np.abs(rel @ [fwd[1], -fwd[0]])
        # in front and inside the field of view (with a margin)
        sel = np.nonzero((ahead > 3.0) & (ahead < 450.0) & (side < 0.45 * ahead + 3.0))[0]
        if sel.size == 0:
            return
        height = world.site.pole_height_m
        arm_m = world.site.pole_arm_m
        sel = sel[np.argsort(-ahead[sel])]
        n_up = 5
        zs = np.linspace(0.0, height, n_up)
        pts = []
        for i in sel:
            xp, yp = poles[i]
            arm_dir = 1.0 if xp < world.mat_left_x_m else -1.0
            pts.extend((xp, yp, z) for z in zs)
            pts.append((xp + arm_dir * arm_m, yp, height + (0.3 if arm_m else 0.0)))
        raw_all, depth_all = project_world(
            self.camera, pose, self.height_m, self.tilt_deg, np.array(pts)
        )
        k = n_up + 1
        value = world.look.poles
        for j in range(len(sel)):
            raw = raw_all[j * k : (j + 1) * k]
            if not np.all(np.isfinite(raw)):
                continue
            width_px = 0.28 * self.camera.fx / float(depth_all[j * k])
            thick = max(1, int(round(width_px)))
            bbox = self._extent(raw, thick + 2)
            if bbox is None:
                continue
            alpha = min(1.0, width_px) if thick == 1 else 1.0
            poly = np.round(raw[:n_up] * 16).astype(np.int32).reshape(-1, 1, 2)
            cv2.polylines(self._mask, [poly], False, alpha, thick, cv2.LINE_AA, shift=4)
            arm = np.round(raw[n_up - 1 :] * 16).astype(np.int32).reshape(-1, 1, 2)
            cv2.polylines(self._mask, [arm], False, alpha, thick, cv2.LINE_AA, shift=4)
            self._blend_mask(img, value, bbox)

    def _extent(self, raw: np.ndarray, margin: int):
        """Pixel bounding box (x0, y0, x1, y1) of projected points, or None when off-screen."""
        lo = raw.min(axis=0)
        hi = raw.max(axis=0)
        if hi[0] < -5 or lo[0] >= self.width + 5 or hi[1] < -5 or lo[1] >= self.height + 5:
            return None
        return (
            int(math.floor(lo[0])) - margin,
            int(math.floor(lo[1])) - margin,
            int(math.ceil(hi[0])) + margin + 1,
            int(math.ceil(hi[1])) + margin + 1,
        )

    def _draw_boxes(self, img, pose, boxes):
        hd = math.radians(pose.heading_deg)
        fwd = np.array([-math.sin(hd), math.cos(hd)])

        def dist(b):
            return (np.array([(b.x0 + b.x1) / 2, (b.y0 + b.y1) / 2]) - [pose.x_m, pose.y_m]) @ fwd

        order = sorted(boxes, key=dist, reverse=True)  # far first: near ones cover them
        corners = np.array(
            [
                [x, y, z]
                for b in order
                for x in (b.x0, b.x1)
                for y in (b.y0, b.y1)
                for z in (b.z0, b.z1)
            ]
        )
        raw_all, depth_all = project_world(self.camera, pose, self.height_m, self.tilt_deg, corners)
        raw_all = raw_all.reshape(-1, 8, 2)
        ok = (depth_all.reshape(-1, 8) >= 0.5).all(axis=1) & np.isfinite(raw_all).all(axis=(1, 2))
        for k in np.nonzero(ok)[0]:
            raw = raw_all[k]
            bbox = self._extent(raw, 2)
            if bbox is None:
                continue
            hull = cv2.convexHull(np.round(raw * 16).astype(np.int32))
            cv2.fillConvexPoly(self._mask, hull, 1.0, cv2.LINE_AA, shift=4)
            self._blend_mask(img, order[k].value, bbox)

    def sensor(self, radiance: np.ndarray, t_s: float) -> np.ndarray:
        """Optics (blur, vignetting), automatic gain, noise and quantisation -> grey uint8.

        The automatic gain control responds partly to the scene (a hot paver coming into view,
        more or less hot mat in the picture) and drifts slowly on its own, as a microbolometer
        camera's AGC and shutter-less drift do. The temporal noise comes from OpenCV's random
        generator: seed it (cv2.setRNGSeed) for repeatable frames, as Scenario.render_frame does.
        """
        img = radiance
        if self.blur_sigma_px > 0:
            img = cv2.GaussianBlur(img, (3, 3), self.blur_sigma_px)
        img = img * self._vignette
        sub = img[::8, ::8]
        mean, std = float(sub.mean()), float(sub.std()) + 1e-3
        if self._agc_ref is None:
            self._agc_ref = (mean, std)
        ref_mean, ref_std = self._agc_ref
        p = self._agc
        gain = (ref_std / std) ** 0.3 * (
            1.0
            + 0.05 * math.sin(2 * math.pi * t_s / 41.0 + p[0])
            + 0.02 * math.sin(2 * math.pi * t_s / 11.3 + p[1])
        )
        centre = mean + 0.3 * (ref_mean - mean)
        offset = 5.0 * math.sin(2 * math.pi * t_s / 67.0 + p[2])
        cv2.randn(self._noise, np.zeros(1), np.full(1, float(self.world.look.noise)))
        img = (img - centre) * gain + (centre + offset) + self._fpn + self._noise
        return np.clip(img, 0, 255).astype(np.uint8)

    def render(
        self,
        pose: Pose,
        t_s: float,
        boxes: tuple[Box, ...] = (),
        mat_end_y: float = 1e9,
    ) -> np.ndarray:
        """One grey uint8 frame (seed OpenCV's generator first for a repeatable noise)."""
        return self.sensor(self.render_radiance(pose, t_s, boxes, mat_end_y), t_s)
