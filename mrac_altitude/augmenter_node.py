"""Kept so `python -m mrac_altitude.augmenter_node` works: runs ``nodes.augmenter``."""

from .nodes.augmenter import main  # noqa: F401

if __name__ == '__main__':
    raise SystemExit(main())
