"""Pure-numpy core of collab_joint_force (no rclpy)."""
