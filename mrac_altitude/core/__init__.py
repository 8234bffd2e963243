"""ROS-free core of mrac_altitude: design, plant, controllers, scenarios, metrics (NED)."""
