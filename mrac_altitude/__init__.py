"""mrac_altitude: MRAC observer-based augmentation of a multirotor's altitude loop."""
