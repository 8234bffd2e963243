"""Kept so `python -m mrac_altitude.recover` works: runs ``tools.recover``."""

from .tools.recover import main  # noqa: F401

if __name__ == '__main__':
    raise SystemExit(main())
