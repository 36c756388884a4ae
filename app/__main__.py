"""`python -m app` and the `rollerpath` entry point.

Besides the command line (`app.cli`), two launches of the desktop program are decided here:
- one argument that is a file or folder RollerPath opens (a double-clicked video or archive, a
  file dropped on the program's icon): the application opens it, or hands it to the copy
  already running;
- `--self-test-dialog` (the Windows Start-menu entry): the self-test with its result in a
  window, not in a console that closes at once.
"""

import os
import sys
from pathlib import Path


def _openable(arg: str) -> bool:
    if arg.startswith("-") or not Path(arg).exists():
        return False
    from app.gui.dragdrop import classify

    return classify(arg) is not None


def main() -> int:
    # OpenCV's own warnings (e.g. which video backend failed) are noise to a user: our messages
    # say what went wrong. Must be set before cv2 is first imported.
    os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")
    argv = sys.argv[1:]
    if argv == ["--self-test-dialog"]:
        from app.gui.application import run_self_test_dialog

        return run_self_test_dialog()
    from app.cli import discover_commands

    if len(argv) == 1 and argv[0] not in discover_commands() and _openable(argv[0]):
        from app.core.settings import ARCHIVE_SUFFIX
        from app.gui.application import run_gui

        path = Path(argv[0])
        if path.suffix.lower() == ARCHIVE_SUFFIX:
            return run_gui(archive=path)
        return run_gui(paths=[path])
    from app.cli import main as cli_main

    return cli_main()


if __name__ == "__main__":
    sys.exit(main())
