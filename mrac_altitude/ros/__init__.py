"""ROS plumbing of the nodes: topics, QoS, messages, diagnostics and parameters."""
