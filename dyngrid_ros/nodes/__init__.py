"""The ROS 2 nodes (rclpy): the mapper, the avoider and their parameters."""
