"""The processing core: numpy and OpenCV only, never Qt.

Everything here runs headless (command line, tests, the GUI's worker thread). The GUI wraps these
functions and generators; it never reimplements them.
"""
