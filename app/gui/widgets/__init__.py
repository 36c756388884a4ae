"""Widgets shared by several forms: the pass-count map view, the video view with its features, and the pass colour palettes."""
