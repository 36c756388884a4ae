"""Render a form offscreen to a PNG (the README's pictures come from here)."""

from __future__ import annotations

from pathlib import Path

from app.core.errors import RollerPathError
from app.gui.forms import FORMS, FormUnavailable, load_form_module


def render_form(
    name: str,
    out: str | Path,
    width: int = 0,
    height: int = 0,
    units: str | None = None,
    night: bool = False,
    palette: str | None = None,
) -> Path:
    """Render form `name` to `out`, in night mode if asked and in the given pass palette."""
    from app.gui import form_setup, theme
    from app.gui.application import ensure_qapp, make_context
    from app.gui.prefs import UiPrefs

    app = ensure_qapp()
    # the picture shows what was asked for, never this computer's own look preferences
    theme.set_prefs(UiPrefs(pass_palette=palette or "standard"), save=False)
    theme.set_night_mode(night)
    if name not in FORMS:
        raise RollerPathError(f"Unknown form {name!r}. Forms: {', '.join(FORMS)}.")
    try:
        module = load_form_module(name)
    except FormUnavailable as exc:
        raise RollerPathError(str(exc)) from exc
    ctx = make_context(screenshot_mode=True)
    if units:
        ctx.settings.units = units
    widget = module.create(ctx)
    if name != "startup":  # the start window installs these itself
        form_setup.install(widget, name, ctx)
    if width and height:
        widget.resize(width, height)
    widget.show()
    for _ in range(5):
        app.processEvents()
    prepare = getattr(module, "prepare_for_screenshot", None)
    if prepare is not None:
        prepare(widget)
    for _ in range(5):
        app.processEvents()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if not widget.grab().save(str(out)):
        raise RollerPathError(f"Could not write the screenshot {out}.")
    widget.close()
    app.processEvents()
    return out
