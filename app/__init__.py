"""RollerPath: pass-count mapping for compaction rollers from one camera, without GNSS."""

__version__ = "0.1.0"
