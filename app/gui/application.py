"""Starting the desktop application: QApplication, logging, settings, the start window."""

from __future__ import annotations

import logging
import sys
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


def run_gui(archive: Path | None = None) -> int:
    """Open the start window (and the archive viewer on `archive`, for a double-clicked file)."""
    app = ensure_qapp()
    from app.gui.errors import install_excepthook
    from app.gui.startup import StartupWindow
    from app.gui.style import app_icon

    install_excepthook()
    app.setWindowIcon(app_icon())
    ctx = make_context()
    window = StartupWindow(ctx)
    window.show()
    if archive is not None:
        ctx.set_for_session("archive_path", str(archive))  # never saved as the default
        window.open_form("archive")
    return app.exec()
