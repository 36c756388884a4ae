"""SIGTERM (and SIGHUP) stop a command the way Ctrl-C does: its own clean-up runs, the exit
code says which signal, and no traceback reaches the console."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from app.cli import StopSignals, stop_signals

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")

SCRIPT = textwrap.dedent(
    """
    import sys, time, types
    from pathlib import Path
    import app.cli as cli

    marker = Path(sys.argv[1])

    def run(args):
        try:
            print("ready", flush=True)  # inside the try: a signal right after it is caught
            while True:
                time.sleep(0.05)
        except KeyboardInterrupt:
            # a command's clean-up: it must be allowed to finish (a second signal is ignored)
            time.sleep(0.3)
            marker.write_text("cleaned up")
            return 130

    fake = types.SimpleNamespace(NAME="wait", HELP="wait", add_arguments=lambda p: None, run=run)
    cli.discover_commands = lambda: {"wait": fake}
    sys.exit(cli.main(["wait"]))
    """
)


def _start(tmp_path):
    script = tmp_path / "wait.py"
    script.write_text(SCRIPT)
    env = {**os.environ, "PYTHONPATH": os.getcwd()}
    proc = subprocess.Popen(
        [sys.executable, str(script), str(tmp_path / "marker")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
    )
    assert proc.stdout.readline().strip() == "ready"
    return proc


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_signal_runs_the_commands_cleanup(tmp_path, sig):
    proc = _start(tmp_path)
    proc.send_signal(sig)
    time.sleep(0.05)
    proc.send_signal(sig)  # a second request while cleaning up does not cut it short
    _out, err = proc.communicate(timeout=30)
    assert proc.returncode == 128 + sig
    assert (tmp_path / "marker").read_text() == "cleaned up"
    assert f"stopped: {signal.Signals(sig).name}" in err
    assert "Traceback" not in err


def test_stop_signals_in_process_and_restored():
    before = signal.getsignal(signal.SIGTERM)
    with stop_signals() as stops:
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(100):
                time.sleep(0.01)
        assert stops.received == "SIGTERM"
        assert stops.exit_code(130) == 128 + signal.SIGTERM
        assert stops.exit_code(2) == 2  # an error stays an error
    assert signal.getsignal(signal.SIGTERM) == before


def test_signal_after_the_command_ended_is_ignored():
    stops = StopSignals()
    stops.install()
    try:
        stops.active = False
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.05)
        assert stops.received is None
    finally:
        stops.uninstall()


def test_console_close_event_interrupts_main_and_waits():
    """The Windows console-close path, driven directly (the ctypes hook only exists there)."""
    stops = StopSignals()
    stops.finished.set()  # the command already finished its clean-up: no wait
    with pytest.raises(KeyboardInterrupt):
        assert stops._on_console_event(2) is True
        for _ in range(100):
            time.sleep(0.01)
    assert stops.received == "console window closed"
    assert stops._on_console_event(0) is False  # Ctrl-C: left to Python's own handler
