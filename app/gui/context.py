"""What every form gets: the settings, where to save them, and a way to open other forms."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from app.core.settings import Settings, save_settings


@dataclass
class AppContext:
    settings: Settings = field(default_factory=Settings)
    settings_warning: str | None = None
    log_warning: str | None = None
    # open_form(name, **kwargs) -> QWidget | None; set by the startup window
    open_form: Callable[..., object] | None = None
    screenshot_mode: bool = False

    def save_settings(self) -> str | None:
        """Persist the settings; returns an error message or None."""
        from app.core.errors import RollerPathError

        try:
            save_settings(self.settings)
        except RollerPathError as exc:
            return str(exc)
        self.settings_warning = None
        return None
