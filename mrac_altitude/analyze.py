"""Kept so `python -m mrac_altitude.analyze` works: runs ``tools.analyze``."""

from .tools.analyze import main  # noqa: F401

if __name__ == '__main__':
    raise SystemExit(main())
