"""What every form gets: the settings, where to save them, and a way to open other forms.

Some values hold "for this session only": a double-clicked archive is opened without becoming
the default archive. `set_for_session` records the value that is on disk beside the one in use,
and `save_settings` writes the value from disk for each of them, so no later save (of any other
setting, from any form) turns a session value into a permanent one. Once the user sets such a
field to something else (in the Settings dialog, say), that choice is theirs and is saved.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from app.core.settings import Settings, save_settings


@dataclass
class AppContext:
    settings: Settings = field(default_factory=Settings)
    settings_warning: str | None = None
    log_warning: str | None = None
    # open_form(name, **kwargs) -> QWidget | None; set by the startup window
    open_form: Callable[..., object] | None = None
    screenshot_mode: bool = False
    # field name -> (value to save, value in use for this session)
    session_only: dict[str, tuple[Any, Any]] = field(default_factory=dict)

    def set_for_session(self, name: str, value: Any) -> None:
        """Use `value` for the settings field `name` until the program ends; never save it."""
        if not any(f.name == name for f in dataclasses.fields(Settings)):
            raise KeyError(f"Settings has no field {name!r}")
        if name in self.session_only:
            saved = self.session_only[name][0]
        else:
            saved = getattr(self.settings, name)
        setattr(self.settings, name, value)
        self.session_only[name] = (saved, value)

    def is_session_only(self, name: str) -> bool:
        entry = self.session_only.get(name)
        return entry is not None and getattr(self.settings, name) == entry[1]

    def settings_to_save(self) -> Settings:
        """The settings as they go to disk: session-only values replaced by the saved ones."""
        restore = {}
        for name, (saved, session) in list(self.session_only.items()):
            if getattr(self.settings, name) == session:
                restore[name] = saved
            else:  # changed since: the user's own choice, saved from now on
                del self.session_only[name]
        return dataclasses.replace(self.settings, **restore)

    def save_settings(self) -> str | None:
        """Persist the settings; returns an error message or None."""
        from app.core.errors import RollerPathError

        try:
            save_settings(self.settings_to_save())
        except RollerPathError as exc:
            return str(exc)
        self.settings_warning = None
        return None
