"""Kept so `python -m mrac_altitude.simulate` works: runs ``tools.simulate``."""

from .tools.simulate import main  # noqa: F401

if __name__ == '__main__':
    raise SystemExit(main())
