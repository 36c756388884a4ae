"""`python -m app site-replay TRAJ.csv --broker URL --site S --roller R`: publish a trajectory.

The trajectory's poses go through the same publisher as a tracking run's (`track --publish`),
so a true trajectory gives the site map its exact pass counts: for tests, demonstrations and the
load bench. Run again with the same --spool and --session after a crash, it resumes: what the
spool holds is not published again, what it had not sent yet is sent first.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from types import SimpleNamespace

from app.commands._site_options import add_broker_arguments, broker_config
from app.commands.options import number as in_range

NAME = "site-replay"
HELP = "publish a trajectory CSV to a site broker as if a roller drove it (tests, demos, load)"
DESCRIPTION = __doc__


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("trajectory", metavar="TRAJ.csv", help="trajectory (frame,time_s,x_m,...)")
    add_broker_arguments(parser)
    parser.add_argument("--site", required=True, help="site name (one MQTT topic level)")
    parser.add_argument("--roller", required=True, help="roller ID (one MQTT topic level)")
    parser.add_argument("--crs", default=None, metavar="EPSG:N", help="georeference system")
    parser.add_argument("--point", action="append", default=[], metavar="X_M,Y_M,E,N")
    parser.add_argument("--roller-width", type=in_range("roller_width_m"), default=2.0, metavar="M")
    parser.add_argument("--cell-size", type=in_range("cell_size_m"), default=0.1, metavar="M")
    parser.add_argument(
        "--required-passes", type=in_range("required_passes"), default=4, metavar="N"
    )
    parser.add_argument(
        "--reference-offset", type=in_range("reference_offset_m"), default=0.0, metavar="M"
    )
    parser.add_argument(
        "--speed",
        type=float,
        default=1.0,
        metavar="X",
        help="1 = the trajectory's own pace, 2 = twice as fast, 0 = as fast as possible",
    )
    parser.add_argument(
        "--spool", default=None, metavar="FILE", help="disk spool (default: beside TRAJ)"
    )
    parser.add_argument(
        "--session", default=None, help="session name (default: from the roller and the file)"
    )
    parser.add_argument(
        "--seconds", type=float, default=None, metavar="S", help="only the first S s of it"
    )
    parser.add_argument(
        "--linger", type=in_range("linger_s", "--linger"), default=30.0, metavar="S"
    )
    parser.add_argument("--json", action="store_true", help="print the link summary as JSON")


def run(args: argparse.Namespace) -> int:
    from app.commands._site_options import georeference_of
    from app.core.errors import RollerPathError
    from app.core.evaluation.metrics import load_trajectory
    from app.core.passmap import PassMapConfig
    from app.core.site.messages import check_name
    from app.core.site.publisher import SitePublisher

    site, roller = check_name(args.site, "site"), check_name(args.roller, "roller")
    if not (args.speed >= 0):
        raise RollerPathError("--speed must be 0 or more.")
    traj = load_trajectory(args.trajectory)
    config = PassMapConfig(
        cell_size_m=args.cell_size,
        roller_width_m=args.roller_width,
        required_passes=args.required_passes,
        reference_offset_m=args.reference_offset,
    )
    config.validate()
    path = Path(args.trajectory)
    spool = Path(args.spool) if args.spool else path.with_name(f"{path.stem}.{roller}.site-spool")
    session = args.session or f"replay-{roller}-{path.stem}"[:100]
    publisher = SitePublisher(
        broker_config(args.broker, args),
        site,
        roller,
        config,
        spool,
        georef=georeference_of(args),
        session=session,
        job_name=path.stem,
        linger_s=args.linger,
    )
    status = "complete"
    try:
        wall0 = time.monotonic()
        t0 = float(traj.time_s[0]) if len(traj.time_s) else 0.0
        for i in range(len(traj.x_m)):
            if args.seconds is not None and float(traj.time_s[i]) - t0 > args.seconds:
                break
            if args.speed > 0 and not publisher.resuming:
                due = wall0 + (float(traj.time_s[i]) - t0) / args.speed
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            elif publisher.resuming:
                wall0 = time.monotonic() - (float(traj.time_s[i]) - t0) / max(args.speed, 1e-9)
            publisher.on_frame(
                SimpleNamespace(
                    x_m=float(traj.x_m[i]),
                    y_m=float(traj.y_m[i]),
                    heading_deg=float(traj.heading_deg[i]),
                )
            )
    except KeyboardInterrupt:
        status = "stopped"
    finally:
        publisher.close(status)
    summary = publisher.link_summary()
    summary["left_in_spool"] = publisher.left_in_spool
    summary["resumed_from_seq"] = publisher.resumed_seq
    if args.json:
        print(json.dumps(summary))
    else:
        print(
            f"published {summary['pass_messages']} pass messages of {roller} to "
            f"{summary['broker']} (site {site}); {publisher.left_in_spool} left in the spool"
        )
    if publisher.problem:
        sys.stderr.write(f"warning: site link: {publisher.problem}\n")
    return 0 if status == "complete" else 130
