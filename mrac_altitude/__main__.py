"""``python -m mrac_altitude NAME [ARGS ...]``: runs the executable NAME (see executables.py)."""

import sys

from mrac_altitude.executables import main

if __name__ == '__main__':
    sys.exit(main())
