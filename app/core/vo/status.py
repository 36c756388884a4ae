"""What the tracker made of a frame: the status names shown, logged and stored.

`FrameStatus` is a `StrEnum`: each member is its own string ("ok", "jump held", ...), so CSV,
JSON and archive rows read exactly as before, and comparing with a plain string still works.
"""

from __future__ import annotations

from enum import StrEnum


class FrameStatus(StrEnum):
    OK = "ok"
    WARMING_UP = "warming up"  # too few mature features: younger ones stand in
    STANDSTILL = "standstill"  # no motion measured (snapped to zero)
    NO_GROUND = "no ground features"  # rotation from the sky only, no translation
    JUMP_HELD = "jump held"  # an implausible step, held
    BLACK = "black"  # unusable frames: they add no motion
    FEATURELESS = "featureless"
    FROZEN = "frozen"  # identical to the last frame

    @property
    def unusable(self) -> bool:
        """A frame that shows nothing to track (no edges or rotation pool to show)."""
        return self in UNUSABLE

    @property
    def tracked(self) -> bool:
        """The frame's motion was measured (the feature set is healthy)."""
        return self in (FrameStatus.OK, FrameStatus.STANDSTILL, FrameStatus.WARMING_UP)


UNUSABLE = frozenset({FrameStatus.BLACK, FrameStatus.FEATURELESS, FrameStatus.FROZEN})
