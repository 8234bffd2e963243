"""Kept so `python -m mrac_altitude.plant_node` works: runs ``nodes.plant``."""

from .nodes.plant import main  # noqa: F401

if __name__ == '__main__':
    raise SystemExit(main())
