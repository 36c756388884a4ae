"""Options and helpers shared by the commands that talk to a site broker (track, site-*)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from app.commands.options import number as in_range


def add_broker_arguments(parser: argparse.ArgumentParser, url_option: str = "--broker") -> None:
    parser.add_argument(
        url_option,
        metavar="mqtt://HOST:PORT",
        default=None,
        help="the site broker (mqtts:// for TLS)",
    )
    parser.add_argument("--mqtt-user", default=None, metavar="USER", help="broker user name")
    parser.add_argument(
        "--mqtt-password", default=None, metavar="PW", help="broker password (default: settings)"
    )
    parser.add_argument(
        "--mqtt-ca", default=None, metavar="CA.pem", help="CA certificate of a TLS broker"
    )


def add_publish_arguments(parser: argparse.ArgumentParser) -> None:
    """track's --publish and its companions (the site and roller come from --site/--roller)."""
    add_broker_arguments(parser, "--publish")
    parser.add_argument(
        "--crs", default=None, metavar="EPSG:N", help="georeference: the coordinate system"
    )
    parser.add_argument(
        "--point",
        action="append",
        default=[],
        metavar="X_M,Y_M,E,N",
        help="georeference control point (two or more, as for `archive georeference`)",
    )
    parser.add_argument(
        "--spool",
        default=None,
        metavar="FILE",
        help="the publisher's disk spool (default: beside the archive, or in the user data folder)",
    )
    parser.add_argument(
        "--publish-linger",
        type=in_range("linger_s", "--publish-linger"),
        default=10.0,
        metavar="S",
        help="at the end, wait up to S seconds for the broker to take what is spooled",
    )


def broker_config(url: str | None, args: argparse.Namespace) -> Any:
    from app.core.settings import load_settings_or_defaults
    from app.core.site.link import BrokerConfig

    settings, _warning = load_settings_or_defaults()
    return BrokerConfig.parse(
        url or settings_url(settings),
        username=getattr(args, "mqtt_user", None) or settings.site_broker_user,
        password=getattr(args, "mqtt_password", None) or settings.site_broker_password,
        ca_file=getattr(args, "mqtt_ca", None) or settings.site_broker_ca_file,
    )


def settings_url(settings: Any) -> str:
    """The broker of the settings as mqtt(s)://HOST:PORT."""
    scheme = "mqtts" if settings.site_broker_tls else "mqtt"
    return f"{scheme}://{settings.site_broker_host or '127.0.0.1'}:{settings.site_broker_port}"


def georeference_of(args: argparse.Namespace) -> Any:
    """The georeference given by --crs and --point (None without them)."""
    from app.core.errors import RollerPathError
    from app.core.georef import fit_georeference, parse_point

    if not args.crs and not args.point:
        return None
    if not args.crs or len(args.point) < 2:
        raise RollerPathError("A georeference needs --crs EPSG:N and two or more --point X,Y,E,N.")
    geo = fit_georeference([parse_point(p) for p in args.point], args.crs)
    for text in geo.warnings():
        sys.stderr.write(f"warning: {text}\n")
    return geo


def default_spool(archive: str | None, site: str, roller: str) -> Path:
    from app.core import paths

    if archive:
        a = Path(archive)
        return a.with_name(f"{a.name}.site-spool")
    return paths.user_data_dir() / "site-spool" / f"{site}-{roller}.sqlite"


def attach_publisher(args: argparse.Namespace, plan: Any, passmap_config: Any) -> Any:
    """track --publish: a SitePublisher added to the plan's recorders (None without --publish).

    The local job never depends on the link: a broker that is down, refuses the login or has a
    bad certificate is reported, the passes wait in the spool, the local map goes on.
    """
    if not getattr(args, "publish", None):
        return None
    from app.core.errors import RollerPathError
    from app.core.settings import load_settings_or_defaults
    from app.core.site.messages import SiteError, check_name
    from app.core.site.publisher import SitePublisher

    settings, _warning = load_settings_or_defaults()
    site_name = args.site or settings.site_name
    roller_id = args.roller or settings.site_roller_id
    if not site_name or not roller_id:
        raise RollerPathError("--publish needs --site S and --roller R (or both in the settings).")
    try:
        site, roller = check_name(site_name, "site"), check_name(roller_id, "roller")
    except SiteError as exc:  # the local job goes on, unpublished
        sys.stderr.write(
            f"warning: not publishing to the site: {exc} The job is tracked locally.\n"
        )
        return None
    publisher = SitePublisher(
        broker_config(args.publish, args),
        site,
        roller,
        passmap_config,
        Path(args.spool) if args.spool else default_spool(args.archive, site, roller),
        georef=georeference_of(args),
        job_name=args.job or "",
        linger_s=args.publish_linger,
    )
    publisher.archive_job = (args.archive, args.job) if args.archive else None
    plan.recorders = (*plan.recorders, publisher)
    return publisher


def report_publisher(publisher: Any) -> None:
    if publisher is None:
        return
    where = getattr(publisher, "archive_job", None)
    if where and publisher.georef is not None:  # the local job gets the georeference too
        from app.core.archive.exports import GEOREF_KEY
        from app.core.archive.store import Archive
        from app.core.errors import RollerPathError

        try:
            with Archive.open(where[0]) as archive:
                archive.set_job_meta(where[1], GEOREF_KEY, publisher.georef.to_dict())
        except RollerPathError as exc:
            sys.stderr.write(f"warning: the job's georeference was not stored: {exc}\n")
    if publisher.problem:
        sys.stderr.write(f"warning: site link: {publisher.problem}\n")
    left = getattr(publisher, "left_in_spool", 0)
    if left:
        sys.stderr.write(
            f"note: {left} site message(s) wait in {publisher.spool.path}; they are sent the "
            "next time a run publishes with this spool.\n"
        )
