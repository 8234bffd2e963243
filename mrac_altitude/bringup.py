"""Kept so `python -m mrac_altitude.bringup` works: runs ``tools.bringup``."""

from .tools.bringup import main  # noqa: F401

if __name__ == '__main__':
    raise SystemExit(main())
