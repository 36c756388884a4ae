"""Helpers of the site tests: a real Mosquitto on a free 127.0.0.1 port, trajectories, truth."""

from __future__ import annotations

import getpass
import json
import os
import shutil
import socket
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

from app.core.passmap import PassGrid, PassMap, PassMapConfig

REPO = Path(__file__).resolve().parents[1]
CONFIG = PassMapConfig(cell_size_m=0.1, roller_width_m=2.0, required_passes=4)
# roller A: local axes = east/north; roller B: turned 180 deg, from the far end of the mat
GEO_A = ["--crs", "EPSG:32615", "--point", "0,0,500000,4000000", "--point", "0,10,500000,4000010"]
GEO_B = [
    "--crs",
    "EPSG:32615",
    "--point",
    "0,0,500003.66,4000012",
    "--point",
    "0,10,500003.66,4000002",
]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Mosquitto:
    """mosquitto -c CONF on 127.0.0.1:PORT; sessions persist across stop/start (a restart)."""

    def __init__(self, folder: Path, extra: str = "", anonymous: bool = True) -> None:
        exe = shutil.which("mosquitto") or (
            "/usr/sbin/mosquitto" if Path("/usr/sbin/mosquitto").exists() else None
        )
        if exe is None:
            pytest.skip("mosquitto is not installed (.ci/run installs it)")
        self.exe = exe
        self.folder = folder
        folder.mkdir(parents=True, exist_ok=True)
        self.port = free_port()
        self.conf = folder / "mosquitto.conf"
        self.conf.write_text(
            f"listener {self.port} 127.0.0.1\n"
            f"allow_anonymous {'true' if anonymous else 'false'}\n"
            f"persistence true\npersistence_location {folder.as_posix()}/\n"
            "max_queued_messages 100000\n"
            # started as root, mosquitto drops to the user "mosquitto", who may not write here
            f"user {getpass.getuser()}\n" + extra,
            encoding="utf-8",
        )
        self.proc: subprocess.Popen | None = None
        self.url = f"mqtt://127.0.0.1:{self.port}"

    def start(self) -> Mosquitto:
        log = open(self.folder / "mosquitto.log", "ab")  # noqa: SIM115
        self.proc = subprocess.Popen([self.exe, "-c", str(self.conf)], stdout=log, stderr=log)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            try:
                with socket.create_connection(("127.0.0.1", self.port), timeout=0.2):
                    return self
            except OSError:
                if self.proc.poll() is not None:
                    raise RuntimeError((self.folder / "mosquitto.log").read_text()) from None
                time.sleep(0.05)
        raise RuntimeError("mosquitto did not start")

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()  # saves the persistent sessions
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self.proc = None


def app_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "app", *args]


def spawn(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        app_cmd(*args),
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
        **kw,
    )


def spawn_replay(broker_url: str, traj: Path, roller: str, *extra: str) -> subprocess.Popen:
    """`site-replay` of one roller's trajectory to site mat1."""
    return spawn(
        "site-replay",
        str(traj),
        "--broker",
        broker_url,
        "--site",
        "mat1",
        "--roller",
        roller,
        *extra,
    )


def spawn_site_map(broker_url: str, out: Path, seconds: int, *extra: str) -> subprocess.Popen:
    """`site-map` of site mat1 into `out`, for at most `seconds`."""
    return spawn(
        "site-map",
        "--broker",
        broker_url,
        "--site",
        "mat1",
        "--out",
        str(out),
        "--seconds",
        str(seconds),
        *extra,
    )


def finish(proc: subprocess.Popen, timeout: float = 90) -> tuple[int, str, str]:
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err


def write_trajectory(path: Path, seed: int, strips: int = 2) -> Path:
    from app.core.evaluation.metrics import save_trajectory
    from app.core.simulate.trajectory import RollingPattern, rolling_trajectory

    pattern = RollingPattern(
        pass_length_m=8.0,
        passes=4,
        strips=strips,
        pause_s=(0.2, 0.3),
        start_still_s=0.2,
        end_still_s=0.2,
        steer_length_m=6.0,
    )
    return save_trajectory(rolling_trajectory(pattern, fps=15, seed=seed), path)


def true_counts(traj_path: Path, geo_args: list[str]) -> Counter:
    """The true pass counts of a trajectory in the site frame (cell index -> passes)."""
    from app.core.evaluation.metrics import load_trajectory
    from app.core.georef import fit_georeference, parse_point
    from app.core.site.publisher import site_pose

    crs = geo_args[1]
    points = [parse_point(geo_args[i + 1]) for i, a in enumerate(geo_args) if a == "--point"]
    geo = fit_georeference(points, crs)
    t = load_trajectory(traj_path)
    pm = PassMap(CONFIG)
    for x, y, h in zip(t.x_m, t.y_m, t.heading_deg):
        pm.update(*site_pose(geo, float(x), float(y), float(h)))
    return grid_counter(pm.grid())


def grid_counter(grid: PassGrid) -> Counter:
    ix0, iy0 = grid.index_origin()
    rows, cols = grid.counts.nonzero()
    return Counter(
        {
            (ix0 + int(c), iy0 + int(r)): int(grid.counts[r, c])
            for r, c in zip(rows.tolist(), cols.tolist())
        }
    )


def combined(out) -> Counter:
    """The site map's counts by site-frame cell (passmap.csv is relative to its origin)."""
    origin = json.loads((out / "summary.json").read_text())["origin_m"]
    di, dj = round(origin["easting"] / 0.1), round(origin["northing"] / 0.1)
    from app.core.passmap import load_passmap_csv

    local = grid_counter(load_passmap_csv(out / "passmap.csv"))
    return Counter({(i + di, j + dj): v for (i, j), v in local.items()})
