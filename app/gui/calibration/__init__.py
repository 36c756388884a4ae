"""The camera-calibration form and its results panel (per-view errors, coverage, advice)."""
