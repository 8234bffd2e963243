"""Flight data in and out: rosbag2 bags and the simulator CSV."""  # noqa: A005
