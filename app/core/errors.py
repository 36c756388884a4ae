"""User-facing errors.

A `RollerPathError` carries a message written for the person using the program: it names the
problem and, where possible, what to do about it. The CLI prints it without a traceback and the
GUI shows it in a message box; anything else that escapes is a bug and goes to the log in full.
"""


class RollerPathError(Exception):
    """An error whose message is fit to show to a user as is."""


class SettingsError(RollerPathError):
    """The settings file is unreadable or invalid."""


class CameraError(RollerPathError):
    """A calibration file is missing, corrupt or does not fit the images."""


class SourceError(RollerPathError):
    """A camera, video file or image folder cannot be opened or read."""


class OutputError(RollerPathError):
    """An output would destroy something the user has (one of the inputs, the open archive)."""
