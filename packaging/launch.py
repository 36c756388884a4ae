"""Entry script of the frozen build (PyInstaller needs a file, not a module path)."""

import sys

from app.__main__ import main

if __name__ == "__main__":
    sys.exit(main())
