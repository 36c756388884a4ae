"""Showing problems to the user: a short message naming the problem and the log, no traceback."""

from __future__ import annotations

import logging
import sys
import traceback

from PySide6.QtWidgets import QMessageBox, QWidget

from app.core.logs import user_message

log = logging.getLogger(__name__)


def show_error(parent: QWidget | None, title: str, message: str) -> None:
    box = QMessageBox(
        QMessageBox.Icon.Warning, title, message, QMessageBox.StandardButton.Ok, parent
    )
    box.setTextInteractionFlags(box.textInteractionFlags())
    box.exec() if not _offscreen() else box.show()


def show_exception(parent: QWidget | None, title: str, exc: BaseException) -> None:
    if not _is_user_error(exc):
        log.error("%s: %s", title, "".join(traceback.format_exception(exc)))
    show_error(parent, title, user_message(exc))


def _is_user_error(exc: BaseException) -> bool:
    from app.core.errors import RollerPathError

    return isinstance(exc, RollerPathError)


def _offscreen() -> bool:
    from PySide6.QtGui import QGuiApplication

    return QGuiApplication.platformName() in ("offscreen", "minimal")


def install_excepthook() -> None:
    """Unhandled exceptions in slots go to the log and a short message box, not to stderr."""

    def hook(exc_type, exc, tb):
        if issubclass(exc_type, KeyboardInterrupt):
            sys.__excepthook__(exc_type, exc, tb)
            return
        log.error("unhandled exception", exc_info=(exc_type, exc, tb))
        try:
            show_error(None, "RollerPath", user_message(exc))
        except Exception:  # never recurse from the hook
            pass

    sys.excepthook = hook
