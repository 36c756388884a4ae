"""Temperatures from a radiometric thermal camera: counts -> degrees C, per-cell temperatures
at each pass, map layers and statistics.

    from app.core.thermal.conversion import load_conversion
    conv = load_conversion("radiometric.yaml")     # linear, two-point or Planck
    temps = conv.to_celsius(raw16)                  # NaN where counts are outside the range

The figures are *surface* temperatures: the camera sees the top of the mat through its
emissivity (asphalt about 0.95) and the reflected sky / surroundings; the core of a thick lift
is hotter. See resources/help/thermal.md.
"""
