"""`python -m app` and the `rollerpath` entry point."""

import os
import sys


def main() -> int:
    # OpenCV's own warnings (e.g. which video backend failed) are noise to a user: our messages
    # say what went wrong. Must be set before cv2 is first imported.
    os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")
    from app.cli import main as cli_main

    return cli_main()


if __name__ == "__main__":
    sys.exit(main())
