"""How good a run is: metrics against ground truth, and the benchmark that measures them.

This package owns the one definition of the figures the project reports (per-pass and
cumulative distance error, ATE, lateral error, pass-map agreement; see DESIGN.md "Metrics"),
loading trajectories to score, and the benchmark that renders the simulator's sites, tracks
them and prints those figures with the speed and memory checks.
"""
