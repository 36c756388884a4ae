"""Camera calibration."""
