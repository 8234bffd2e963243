"""Kept so `python -m mrac_altitude.campaign` works: runs ``tools.campaign``."""

from .tools.campaign import main  # noqa: F401

if __name__ == '__main__':
    raise SystemExit(main())
