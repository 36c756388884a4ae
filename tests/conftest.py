"""Test configuration: headless Qt, private user folders, no threads left running."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import pytest

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO_ROOT.parent / "shared" / "data"


@pytest.fixture(autouse=True)
def private_home(tmp_path_factory, monkeypatch):
    """Every test gets its own settings, logs, data and archive folders."""
    home = tmp_path_factory.mktemp("home")
    monkeypatch.setenv("ROLLERPATH_HOME", str(home))
    yield home


@pytest.fixture(autouse=True)
def no_leftover_threads():
    before = {t.ident for t in threading.enumerate()}
    yield
    leftover = [
        t for t in threading.enumerate() if t.ident not in before and t.is_alive() and not t.daemon
    ]
    for t in leftover:
        t.join(timeout=5)
    still = [t.name for t in leftover if t.is_alive()]
    assert not still, f"test left threads running: {still}"


@pytest.fixture
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared data folder {SHARED_DATA} not present")
    return SHARED_DATA


@pytest.fixture
def startup_window(qtbot):
    """The start window, shown; afterwards its forms and any message box are closed."""
    from PySide6.QtWidgets import QApplication, QMessageBox

    from app.gui.application import make_context
    from app.gui.startup import StartupWindow

    ctx = make_context(screenshot_mode=True)
    win = StartupWindow(ctx)
    qtbot.addWidget(win)
    win.show()
    yield win
    for w in list(win.forms.values()):
        w.close()
    for w in QApplication.topLevelWidgets():
        if isinstance(w, QMessageBox):
            w.close()
