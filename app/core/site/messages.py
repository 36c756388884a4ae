"""The site messages: topics, the JSON payloads with their format version, and validation.

Topics (MQTT, one tree per site)::

    rollerpath/<site>/<roller>/job      retained, QoS 1: job frame, georeference, pass-map set-up
    rollerpath/<site>/<roller>/pose     QoS 0, a few per second: where the roller is
    rollerpath/<site>/<roller>/passes   QoS 1: the cells one step of the drum line swept
    rollerpath/<site>/<roller>/status   retained, QoS 1: running / finished / offline (last will)
    rollerpath/<site>/<roller>/resend   QoS 1, from a site map: send passes from_seq..to_seq again

Every payload is one JSON object with ``"v": FORMAT_VERSION``, the roller, and the publisher's
``session`` (one per run; a resumed replay keeps its session). Pass messages carry a sequence
number ``seq`` (1, 2, ... within a session): a receiver counts each (roller, session, seq) once,
so a message sent twice (QoS 1 redelivery, a resent spool) is never counted twice.

Cells of a pass message are global cell indices: in the *site frame* (the georeference's
projected system, in metres: cell (i, j) has its centre at (i * cell, j * cell) metres east and
north) when the roller has a georeference, else in the roller's own job frame (``"frame":
"local"``), which a site map keeps apart. They are sent compactly as an origin plus offsets:
``"i0", "j0", "di": [...], "dj": [...]``.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from typing import Any

from app.core.errors import RollerPathError

FORMAT_VERSION = 1
ROOT = "rollerpath"
KINDS = ("job", "pose", "passes", "status", "resend")
STATES = ("running", "finished", "offline", "stopped", "failed")
MAX_CELLS = 200_000  # cells in one pass message: more is not one drum-line step
_NAME_RE = re.compile(r"^[A-Za-z0-9_.\- ]{1,64}$")


class SiteError(RollerPathError):
    """A bad site set-up (name, broker address, login) or an unusable message."""


class MessageError(SiteError):
    """A payload that is not a valid site message (malformed, or of a newer format)."""


def check_name(value: str, what: str) -> str:
    """A site or roller name usable as one topic level (no MQTT wildcards or separators)."""
    text = str(value).strip()
    bad = sorted({c for c in text if c in "+#/"})
    if bad:
        raise SiteError(
            f"The {what} name {text!r} contains {' '.join(repr(c) for c in bad)}: MQTT uses "
            "'+' and '#' as wildcards and '/' between topic levels, so a name may not hold them."
        )
    if not _NAME_RE.match(text) or text.startswith("$"):
        raise SiteError(
            f"The {what} name {text!r} must be 1 to 64 letters, digits, spaces, '.', '_' or '-'."
        )
    return text


def topic(site: str, roller: str, kind: str) -> str:
    if kind not in KINDS:
        raise ValueError(f"unknown message kind {kind!r}")
    return f"{ROOT}/{check_name(site, 'site')}/{check_name(roller, 'roller')}/{kind}"


def site_filter(site: str) -> str:
    """The subscription that receives every roller's messages of a site."""
    return f"{ROOT}/{check_name(site, 'site')}/+/+"


def split_topic(name: str) -> tuple[str, str, str]:
    """(site, roller, kind) of a site topic; MessageError for any other topic."""
    parts = name.split("/")
    if len(parts) != 4 or parts[0] != ROOT or parts[3] not in KINDS:
        raise MessageError(f"{name!r} is not a RollerPath site topic")
    return parts[1], parts[2], parts[3]


# ---------------------------------------------------------------------- encoding
def encode(kind: str, roller: str, session: str, **fields: Any) -> bytes:
    body = {"v": FORMAT_VERSION, "kind": kind, "roller": roller, "session": session}
    body.update(fields)
    return json.dumps(body, separators=(",", ":"), allow_nan=False).encode("utf-8")


def encode_cells(ix: Any, iy: Any) -> dict[str, Any]:
    """Cell indices as an origin and small offsets (the compact form of a pass message)."""
    xs = [int(v) for v in ix]
    ys = [int(v) for v in iy]
    if not xs:
        return {"i0": 0, "j0": 0, "di": [], "dj": []}
    i0, j0 = min(xs), min(ys)
    return {"i0": i0, "j0": j0, "di": [x - i0 for x in xs], "dj": [y - j0 for y in ys]}


@dataclass(frozen=True)
class Message:
    kind: str
    roller: str
    session: str
    body: dict


def _int(body: dict, key: str, low: int | None = None) -> int:
    value = body.get(key)
    if isinstance(value, bool) or not isinstance(value, int):
        raise MessageError(f"field {key!r} must be a whole number (got {value!r})")
    if low is not None and value < low:
        raise MessageError(f"field {key!r} must be at least {low} (got {value})")
    return value


def _num(body: dict, key: str, optional: bool = False) -> float | None:
    value = body.get(key)
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise MessageError(f"field {key!r} must be a finite number (got {value!r})")
    return float(value)


def decode(topic_name: str, payload: bytes) -> Message:
    """A validated message; MessageError naming the problem otherwise."""
    _site, roller, kind = split_topic(topic_name)
    try:
        body = json.loads(payload.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise MessageError(f"not JSON ({exc})") from None
    if not isinstance(body, dict):
        raise MessageError("not a JSON object")
    version = body.get("v")
    if isinstance(version, bool) or not isinstance(version, int):
        raise MessageError(f"no format version (field 'v' is {version!r})")
    if version > FORMAT_VERSION:
        raise MessageError(
            f"format version {version} is newer than this program's ({FORMAT_VERSION}): "
            "update RollerPath on this computer"
        )
    if version < 1:
        raise MessageError(f"unknown format version {version}")
    if body.get("kind") != kind:
        raise MessageError(f"kind {body.get('kind')!r} does not match the topic's {kind!r}")
    if body.get("roller") != roller:
        raise MessageError(f"roller {body.get('roller')!r} does not match the topic's {roller!r}")
    session = body.get("session")
    if not isinstance(session, str) or not session or len(session) > 100:
        raise MessageError("no session")
    if kind == "passes":
        _validate_passes(body)
    elif kind == "pose":
        for key in ("x", "y", "heading_deg", "t"):
            _num(body, key)
    elif kind == "status":
        if body.get("state") not in STATES:
            raise MessageError(f"unknown state {body.get('state')!r}")
        if "last_seq" in body:
            _int(body, "last_seq", 0)
    elif kind == "job":
        _validate_job(body)
    elif kind == "resend":
        lo, hi = _int(body, "from_seq", 1), _int(body, "to_seq", 1)
        if hi < lo or hi - lo > 1_000_000:
            raise MessageError(f"bad resend range {lo}..{hi}")
    return Message(kind, roller, session, body)


def _validate_passes(body: dict) -> None:
    _int(body, "seq", 1)
    if body.get("frame") not in ("site", "local"):
        raise MessageError(f"field 'frame' must be 'site' or 'local' (got {body.get('frame')!r})")
    _num(body, "t")
    _int(body, "i0")
    _int(body, "j0")
    di, dj = body.get("di"), body.get("dj")
    if not isinstance(di, list) or not isinstance(dj, list) or len(di) != len(dj):
        raise MessageError("fields 'di' and 'dj' must be lists of equal length")
    if len(di) > MAX_CELLS:
        raise MessageError(f"{len(di)} cells in one message (at most {MAX_CELLS})")
    for v in di + dj:
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise MessageError("cell offsets must be whole numbers >= 0")


def _validate_job(body: dict) -> None:
    cell = _num(body, "cell_size_m")
    assert cell is not None
    if not 0 < cell <= 10:
        raise MessageError(f"cell size {cell} m is out of range")
    width = _num(body, "roller_width_m")
    assert width is not None
    if not 0 < width <= 20:
        raise MessageError(f"roller width {width} m is out of range")
    _int(body, "required_passes", 1)
    geo = body.get("georef")
    if geo is not None:
        from app.core.georef import Georeference, GeorefError

        try:
            Georeference.from_dict(geo)
        except GeorefError as exc:
            raise MessageError(f"bad georeference: {exc}") from None


def cells_of(body: dict) -> tuple[list[int], list[int]]:
    """The global cell indices of a validated pass message."""
    i0, j0 = int(body["i0"]), int(body["j0"])
    return [i0 + d for d in body["di"]], [j0 + d for d in body["dj"]]
