"""`python -m app site-bench`: load test of the site link (not part of the test suite).

Starts Mosquitto on a free 127.0.0.1 port (or uses --broker), a `site-map` subscriber, and N
`site-replay` rollers that publish simulated trajectories at their full frame rate for
--seconds. Reports the pass-message rate, the CPU time of the broker, the subscriber and the
rollers (per wall second), and the delay from a pass message's creation to its count in the
site map (median, 99th percentile). Only 127.0.0.1 traffic.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

NAME = "site-bench"
HELP = "load test: N simulated rollers publishing to one broker; rate, CPU and delays"
DESCRIPTION = __doc__


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--rollers", type=int, default=10, metavar="N")
    parser.add_argument("--seconds", type=float, default=120.0, metavar="S")
    parser.add_argument("--fps", type=float, default=30.0, help="frame rate of the rollers")
    parser.add_argument(
        "--speed", type=float, default=1.0, help="replay speed (1 = real time, 0 = flat out)"
    )
    parser.add_argument("--broker", default=None, help="an existing broker (default: Mosquitto)")
    parser.add_argument("--embedded", action="store_true", help="run the embedded amqtt broker")
    parser.add_argument("--json", action="store_true")


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a running process (Linux /proc; 0 elsewhere)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError, AttributeError):
        return 0.0


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def run(args: argparse.Namespace) -> int:
    from app.commands.broker import mosquitto_config
    from app.core.errors import RollerPathError
    from app.core.evaluation.metrics import save_trajectory
    from app.core.simulate.trajectory import RollingPattern, rolling_trajectory

    if args.rollers < 1 or not args.seconds > 0:
        raise RollerPathError("--rollers must be at least 1 and --seconds more than 0.")
    tmp = Path(tempfile.mkdtemp(prefix="rollerpath-site-bench-"))
    py = [sys.executable, "-m", "app"]
    procs: list[subprocess.Popen] = []
    broker = None
    try:
        url = args.broker
        if url is None:
            port = _free_port()
            if args.embedded:
                broker = subprocess.Popen(
                    [*py, "broker", "--port", str(port), "--bind", "127.0.0.1"]
                )
            else:
                exe = shutil.which("mosquitto") or "/usr/sbin/mosquitto"
                if not Path(exe).exists():
                    raise RollerPathError("Mosquitto is not installed (or give --broker).")
                conf = mosquitto_config(port, "127.0.0.1", tmp)
                import getpass

                with conf.open("a", encoding="utf-8") as f:
                    f.write(f"user {getpass.getuser()}\n")
                broker = subprocess.Popen(
                    [exe, "-c", str(conf)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
                )
            url = f"mqtt://127.0.0.1:{port}"
            time.sleep(1.5)
        names = [f"R{i + 1:02d}" for i in range(args.rollers)]
        trajs = []
        pattern = RollingPattern(pass_length_m=40.0, passes=40, strips=3, pause_s=(0.5, 1.0))
        for i, name in enumerate(names):
            path = save_trajectory(
                rolling_trajectory(pattern, fps=args.fps, seed=100 + i), tmp / f"{name}.csv"
            )
            trajs.append(path)
        out = tmp / "site"
        sm = subprocess.Popen(
            [
                *py,
                "site-map",
                "--broker",
                url,
                "--site",
                "bench",
                "--out",
                str(out),
                "--seconds",
                str(args.seconds + 60),
                "--rollers",
                ",".join(names),
                "--json",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )
        time.sleep(2.0)
        t0 = time.monotonic()
        cpu0 = {"broker": _cpu_s(broker.pid) if broker else 0.0, "site_map": _cpu_s(sm.pid)}
        for i, (name, path) in enumerate(zip(names, trajs)):
            e = 500000 + 10 * i
            procs.append(
                subprocess.Popen(
                    [
                        *py,
                        "site-replay",
                        str(path),
                        "--broker",
                        url,
                        "--site",
                        "bench",
                        "--roller",
                        name,
                        "--seconds",
                        str(args.seconds),
                        "--speed",
                        str(args.speed),
                        "--crs",
                        "EPSG:32615",
                        "--point",
                        f"0,0,{e},4000000",
                        "--point",
                        f"0,10,{e},4000010",
                        "--json",
                    ],
                    stdout=subprocess.PIPE,
                    stderr=subprocess.DEVNULL,
                    text=True,
                )
            )
        peak: dict[str, float] = {}
        cpu_b, cpu_s = cpu0["broker"], cpu0["site_map"]
        while any(p.poll() is None for p in procs):
            for p in procs:
                if p.poll() is None:
                    peak[str(p.pid)] = _cpu_s(p.pid)
            cpu_b = _cpu_s(broker.pid) if broker else 0.0
            cpu_s = _cpu_s(sm.pid)
            time.sleep(0.5)
        wall = time.monotonic() - t0
        roller_cpu = sum(peak.values())
        messages = 0
        for p in procs:
            text, _ = p.communicate()
            try:
                messages += int(json.loads(text.strip().splitlines()[-1])["pass_messages"])
            except (ValueError, IndexError, KeyError):
                pass
        sm_out, _ = sm.communicate(timeout=120)
        summary = json.loads(sm_out)
        result = {
            "rollers": args.rollers,
            "seconds": round(wall, 1),
            "fps": args.fps,
            "speed": args.speed,
            "broker": "amqtt" if args.embedded else ("given" if args.broker else "mosquitto"),
            "pass_messages": messages,
            "pass_messages_per_s": round(messages / wall, 1),
            "pose_messages_per_s": round(args.rollers * 4.0, 1),
            "received": summary["delay_s"]["count"],
            "complete": summary["complete"],
            "delay_median_s": summary["delay_s"]["median"],
            "delay_p99_s": summary["delay_s"]["p99"],
            "cpu_broker_pct": round(100 * (cpu_b - cpu0["broker"]) / wall, 1),
            "cpu_site_map_pct": round(100 * (cpu_s - cpu0["site_map"]) / wall, 1),
            "cpu_per_roller_pct": round(100 * roller_cpu / wall / args.rollers, 1),
            "cells_rolled": summary["coverage"]["cells_rolled"],
        }
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
        if broker is not None:
            broker.terminate()
            broker.wait(10)
        shutil.rmtree(tmp, ignore_errors=True)
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:<22} {v}")
    return 0
