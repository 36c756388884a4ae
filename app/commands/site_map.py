"""`python -m app site-map --broker URL --site S --out DIR`: the combined map of a site's rollers.

Subscribes to every roller of site S and combines their passes in the site frame (the
georeference's system): a cell rolled twice by one roller and once by another has 3. Rollers
without a georeference are listed apart and never counted. Ends after --seconds, or once every
roller it saw has finished and all its pass messages arrived, and then writes DIR/passmap.csv,
DIR/passmap.png and DIR/summary.json (the coverage figures and histogram of `track`, plus each
roller's link state and the pass -> map delays). With --archive DB --job NAME the combined map is
also recorded as one job, georeferenced, so that `archive export` writes its PNG, Veta, GeoJSON
and PDF like any job's.

Start it before the rollers: it then gets every pass (its session persists on the broker).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from app.commands._site_options import add_broker_arguments, broker_config
from app.commands.options import number as in_range

NAME = "site-map"
HELP = "combine the passes of every roller of a site (MQTT) into one map; write and record it"
DESCRIPTION = __doc__


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    add_broker_arguments(parser)
    parser.add_argument("--site", required=True, help="site name")
    parser.add_argument("--out", required=True, metavar="DIR", help="folder for the results")
    parser.add_argument("--archive", metavar="DB", help="record the combined map in this archive")
    parser.add_argument("--job", metavar="NAME", help="job name in the archive")
    parser.add_argument(
        "--seconds", type=float, default=None, metavar="N", help="end after N seconds"
    )
    parser.add_argument(
        "--rollers",
        default="",
        metavar="A,B,...",
        help="also wait for these rollers to finish (not only those seen so far)",
    )
    parser.add_argument(
        "--required-passes", type=in_range("required_passes"), default=None, metavar="N"
    )
    parser.add_argument(
        "--name", default=None, help="subscriber name (fixed client id: a persistent session)"
    )
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(args: argparse.Namespace) -> int:
    from app.core.errors import RollerPathError
    from app.core.site.messages import check_name
    from app.core.site.sitemap import SiteMap
    from app.core.site.subscriber import SiteSubscriber

    site = check_name(args.site, "site")
    if bool(args.archive) != bool(args.job):
        raise RollerPathError("--archive and --job go together: give both or neither.")
    if args.seconds is not None and not args.seconds > 0:
        raise RollerPathError("--seconds must be more than 0.")
    config = broker_config(args.broker, args)
    sitemap = SiteMap(site, required_passes=args.required_passes or 0)
    for name in filter(None, (r.strip() for r in args.rollers.split(","))):
        sitemap.expect(check_name(name, "roller"))
    sub = SiteSubscriber(config, sitemap, name=args.name or f"cli-{site}")
    t0 = time.monotonic()
    reason = "stopped"
    reported = ""
    try:
        while True:
            if sub.problem and sub.problem != reported:
                reported = sub.problem
                sys.stderr.write(f"warning: site link: {sub.problem}\n")
            if sitemap.complete:
                reason = "every roller finished"
                break
            if args.seconds is not None and time.monotonic() - t0 >= args.seconds:
                reason = f"{args.seconds:g} s elapsed"
                break
            time.sleep(0.05)
    except KeyboardInterrupt:
        reason = "stopped (Ctrl-C)"
    finally:
        sub.stop()
    result = write_outputs(sitemap, Path(args.out), reason, config.url, args.archive, args.job)
    result["resend_requests"] = sub.resend_requests
    if sub.fatal:
        result["link_problem"] = sub.problem
    if args.json:
        print(json.dumps(result))
    else:
        cov = result["coverage"]
        print(f"site              {site} ({result['crs'] or 'no georeferenced roller'})")
        print(f"ended             {reason}")
        for r in result["rollers"]:
            where = "in the count" if r["in_count"] else f"apart: {r['apart']}"
            print(
                f"roller {r['roller']:<10} {r['state']:<9} {r['pass_messages']} messages, {where}"
            )
        print(f"area rolled       {cov['area_rolled_m2']:.1f} m2 (combined)")
        print(f"results in        {result['folder']}")
    if sub.fatal and not sitemap.rollers:
        raise RollerPathError(f"site link: {sub.problem}")
    return 0


def _percentile(values: list[float], q: float) -> float | None:
    if not values:
        return None
    import numpy as np

    return round(float(np.percentile(np.asarray(values), q)), 4)


def write_outputs(
    sitemap: Any, out: Path, reason: str, url: str, archive: str | None, job: str | None
) -> dict:
    from app.core.fileio import atomic_write_text
    from app.core.jobs.output import stats_dict
    from app.core.passmap import grid_statistics, save_passmap_csv, save_passmap_png

    out.mkdir(parents=True, exist_ok=True)
    grid, origin = site_origin_grid(sitemap.grid())
    required = sitemap.required_passes or 4
    stats = grid_statistics(grid, required)
    save_passmap_csv(grid, out / "passmap.csv")
    longest = max(grid.counts.shape) if grid.counts.size else 1
    save_passmap_png(grid, out / "passmap.png", required, scale=max(1, min(8, 800 // longest)))
    rollers = sitemap.snapshot()
    for r in rollers:
        r["colour"] = "#{:02x}{:02x}{:02x}".format(*r["colour"])
    result: dict[str, Any] = {
        "site": sitemap.site,
        "broker": url,
        "ended": reason,
        "complete": sitemap.complete,
        "crs": sitemap.crs,
        "frame": "metres east and north of the origin, in the CRS (passmap.csv's x_m, y_m)",
        "origin_m": {"easting": origin[0], "northing": origin[1]},
        "georeference": _georef(sitemap.crs, origin),
        "cell_size_m": grid.cell_size_m,
        "coverage": stats_dict(stats),
        "rollers": rollers,
        "rejected_messages": sitemap.rejected,
        "notes": list(sitemap.notes),
        "delay_s": {
            "count": len(sitemap.delays_s),
            "median": _percentile(sitemap.delays_s, 50),
            "p99": _percentile(sitemap.delays_s, 99),
        },
        "folder": str(out),
        "files": {n: str(out / n) for n in ("passmap.csv", "passmap.png", "summary.json")},
    }
    if archive:
        result["archive"] = str(archive)
        result["job"] = record_combined(sitemap, grid, stats, origin, archive, job or "site map")
    atomic_write_text(out / "summary.json", json.dumps(result, indent=2) + "\n")
    return result


def site_origin_grid(grid: Any) -> tuple[Any, tuple[float, float]]:
    """The combined grid in a frame with a round origin (a whole number of cells and of 100 m),
    so that the numbers stay small; returns (grid, (origin east m, origin north m))."""
    from app.core.site.sitemap import round_origin, shifted

    oi, oj = round_origin(grid)
    cell = grid.cell_size_m
    return shifted(grid, (oi, oj)), (round(oi * cell, 9), round(oj * cell, 9))


def _georef(crs: str, origin: tuple[float, float]) -> dict | None:
    """The georeference of the origin frame: a shift to the origin in the site's system."""
    if not crs:
        return None
    from app.core.georef import Georeference, crs_unit_m

    unit = crs_unit_m(crs)
    return Georeference(
        crs=crs,
        rotation_deg=0.0,
        scale=1.0,
        easting0=origin[0] / unit,
        northing0=origin[1] / unit,
    ).to_dict()


def record_combined(
    sitemap: Any, grid: Any, stats: Any, origin: tuple[float, float], archive: str, job: str
) -> str:
    """The combined map as one archive job, in the origin frame, with its georeference."""
    from app.core.archive.exports import GEOREF_KEY
    from app.core.archive.store import Archive

    rollers = [r for r in sitemap.snapshot() if r["in_count"]]
    widths = [r["roller_width_m"] for r in rollers]
    meta = {
        "site": sitemap.site,
        "source": f"site map of {sitemap.site}",
        "roller": "+".join(r["roller"] for r in rollers),
        "roller_width_m": max(widths) if widths else 2.0,
        "required_passes": stats.required_passes,
        "cell_size_m": grid.cell_size_m,
    }
    with Archive.open(archive) as arch:
        rec = arch.start_job(job, **meta)
        name = rec.name
        rec.on_passmap(1, grid, stats)
        rec.close("complete")
        geo = _georef(sitemap.crs, origin)
        if geo is not None:
            arch.set_job_meta(name, GEOREF_KEY, geo)
    return name
