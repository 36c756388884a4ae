"""Starting the desktop application: QApplication, logging, settings, the start window."""

from __future__ import annotations

import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from app.core.logs import setup_logging
from app.core.settings import load_settings_or_defaults
from app.gui.context import AppContext

log = logging.getLogger(__name__)


def make_context(screenshot_mode: bool = False) -> AppContext:
    logs = setup_logging()
    settings, warning = load_settings_or_defaults()
    if warning:
        log.warning(warning)
    return AppContext(
        settings=settings,
        settings_warning=warning,
        log_warning=logs.warning,
        screenshot_mode=screenshot_mode,
    )


def _qt_message(mode, context, message: str) -> None:
    """Qt's own messages go to our log, not to the user's terminal."""
    from PySide6.QtCore import QtMsgType

    level = (
        logging.DEBUG if mode in (QtMsgType.QtDebugMsg, QtMsgType.QtInfoMsg) else logging.WARNING
    )
    logging.getLogger("qt").log(level, "%s", message)


def ensure_qapp():
    import pyqtgraph as pg
    from PySide6.QtCore import qInstallMessageHandler
    from PySide6.QtWidgets import QApplication

    app = QApplication.instance()
    if app is None:
        qInstallMessageHandler(_qt_message)
        app = QApplication(sys.argv[:1])
        app.setApplicationName("RollerPath")
        app.setOrganizationName("RollerPath")
        pg.setConfigOptions(imageAxisOrder="row-major", antialias=True)
    return app


def run_gui(archive: Path | None = None, paths: Sequence[str | Path] = ()) -> int:
    """Open the start window, or hand the files to the RollerPath already running.

    `archive` is a double-clicked job archive: it opens in the archive viewer and is the archive
    for this session only. `paths` are other files to open (videos, images, calibrations).
    """
    app = ensure_qapp()
    from app.gui import theme
    from app.gui.dragdrop import open_paths
    from app.gui.errors import install_excepthook
    from app.gui.single_instance import InstanceServer, hand_over
    from app.gui.startup import StartupWindow
    from app.gui.style import app_icon

    files = [*([archive] if archive is not None else []), *paths]
    setup_logging()
    if hand_over(files):
        log.info("handed %s to the running RollerPath", [str(f) for f in files])
        return 0
    install_excepthook()
    app.setWindowIcon(app_icon())
    ctx = make_context()
    theme.apply(app)
    window = StartupWindow(ctx)
    window.show()

    def received(handed: list[str]) -> None:
        opened = open_paths(ctx, handed) if handed else []
        log.info("opened %s from another launch in %s", handed, opened or ["the start window"])
        if not opened:
            window.showNormal() if window.isMinimized() else window.show()
            window.raise_()
            window.activateWindow()

    server = InstanceServer(received)
    server.listen()
    if archive is not None:
        ctx.set_for_session("archive_path", str(archive))  # never saved as the default
        window.open_form("archive")
    if paths:
        open_paths(ctx, list(paths))
    try:
        return app.exec()
    finally:
        server.close()


def run_self_test_dialog() -> int:
    """The Start-menu self-test: the same checks, the result in a window that stays open."""
    app = ensure_qapp()
    from PySide6.QtGui import QFont
    from PySide6.QtWidgets import QMessageBox

    from app.gui import theme
    from app.gui.style import app_icon
    from app.selftest import run_self_test

    setup_logging()
    app.setWindowIcon(app_icon())
    theme.apply(app)
    lines: list[str] = []
    status = run_self_test(lines.append)
    passed = status == 0
    box = QMessageBox(
        QMessageBox.Icon.Information if passed else QMessageBox.Icon.Critical,
        "RollerPath self-test",
        "This installation works." if passed else "The self-test found a problem.",
    )
    box.setObjectName("self_test_result")
    box.setInformativeText(lines[-1] if lines else "")
    box.setDetailedText("\n".join(lines))
    font = QFont("monospace")
    font.setStyleHint(QFont.StyleHint.Monospace)
    box.setFont(font)
    box.setStandardButtons(QMessageBox.StandardButton.Close)
    box.exec()
    return status
