"""``python -m dgac``: the ``dgac`` command line, for environments without the console script on PATH."""

from __future__ import annotations

import sys

from dgac.cli.main import main

if __name__ == "__main__":
    sys.exit(main())
