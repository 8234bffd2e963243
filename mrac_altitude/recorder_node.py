"""Kept so `python -m mrac_altitude.recorder_node` works: runs ``nodes.recorder``."""

from .nodes.recorder import main  # noqa: F401

if __name__ == '__main__':
    raise SystemExit(main())
