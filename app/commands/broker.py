"""`python -m app broker --port N`: run an MQTT broker for a site without one.

The embedded broker is amqtt (a maintained Python broker); with --mosquitto (or when amqtt is
missing) it runs Eclipse Mosquitto when that is installed. Point every roller's --publish (and
the site map's --broker) at mqtt://THIS-LAPTOP:N. Ctrl-C stops it.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

NAME = "broker"
HELP = "run the embedded MQTT broker (amqtt, or Mosquitto when installed) for a site"
DESCRIPTION = __doc__


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--port", type=int, default=1883, metavar="N", help="TCP port (1883)")
    parser.add_argument(
        "--bind", default="0.0.0.0", metavar="ADDR", help="address to listen on (all)"
    )
    parser.add_argument(
        "--mosquitto", action="store_true", help="run Mosquitto instead of the embedded broker"
    )


def mosquitto_config(port: int, bind: str, folder: Path) -> Path:
    """A Mosquitto config: anonymous on one port, sessions kept across restarts on disk."""
    conf = folder / "mosquitto.conf"
    conf.write_text(
        f"listener {port} {bind}\nallow_anonymous true\npersistence true\n"
        f"persistence_location {folder.as_posix()}/\nautosave_interval 5\n"
        "max_queued_messages 100000\n",
        encoding="utf-8",
    )
    return conf


def run(args: argparse.Namespace) -> int:
    from app.core.errors import RollerPathError

    if not 0 < args.port < 65536:
        raise RollerPathError(f"--port must be between 1 and 65535 (got {args.port}).")
    amqtt_ok = True
    try:
        import amqtt.broker  # noqa: F401
    except ImportError:
        amqtt_ok = False
    if args.mosquitto or not amqtt_ok:
        exe = shutil.which("mosquitto")
        if exe is None:
            raise RollerPathError(
                "Mosquitto is not installed (and the embedded broker amqtt is missing): "
                "install one of them."
            )
        with tempfile.TemporaryDirectory(prefix="rollerpath-broker-") as tmp:
            conf = mosquitto_config(args.port, args.bind, Path(tmp))
            sys.stderr.write(f"Mosquitto on mqtt://{args.bind}:{args.port} (Ctrl-C stops it)\n")
            try:
                return subprocess.call([exe, "-c", str(conf)])
            except KeyboardInterrupt:
                return 0
    return _run_amqtt(args.port, args.bind)


def _run_amqtt(port: int, bind: str) -> int:
    import time

    from app.core.site.embedded import EmbeddedBroker

    broker = EmbeddedBroker(port, bind).start()
    sys.stderr.write(f"embedded broker (amqtt) on mqtt://{bind}:{port} (Ctrl-C stops it)\n")
    try:
        while broker.running:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        broker.stop()
    return 0
