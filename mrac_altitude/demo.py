"""Kept so `python -m mrac_altitude.demo` works: runs ``tools.demo``."""

from .tools.demo import main  # noqa: F401

if __name__ == '__main__':
    raise SystemExit(main())
