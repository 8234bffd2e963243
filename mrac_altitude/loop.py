"""Kept so `python -m mrac_altitude.loop` works: runs ``nodes.loop`` (the composed loop)."""

from .nodes.loop import main  # noqa: F401

if __name__ == '__main__':
    raise SystemExit(main())
