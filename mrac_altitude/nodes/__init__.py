"""The rclpy nodes (plant, baseline, augmenter, recorder) and the way each runs."""
