"""The ground-plane (homography) form: the pick view on the mat edges, the geometry diagram and the top-down check."""
