"""Render a form offscreen to a PNG (the README's pictures come from here)."""

from __future__ import annotations

from pathlib import Path

from app.core.errors import RollerPathError
from app.gui.forms import FORMS, FormUnavailable, load_form_module


def render_form(
    name: str, out: str | Path, width: int = 0, height: int = 0, units: str | None = None
) -> Path:
    from app.gui.application import ensure_qapp, make_context

    app = ensure_qapp()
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
