"""Kept so `python -m mrac_altitude.baseline_node` works: runs ``nodes.baseline``."""

from .nodes.baseline import main  # noqa: F401

if __name__ == '__main__':
    raise SystemExit(main())
