"""Where frames come from: live cameras, video files, image folders and globs, and the demo.

This package owns turning a user's "source" (a camera index, a file, a folder, a pattern, or
`demo`) into a stream of timestamped greyscale frames with reconnects, pacing and clear errors
when a source will not open or drops out. It knows nothing about tracking or pass maps.
"""
