"""MCAP logging helpers of hp-twin that need no rclpy (schema text, readers, writers)."""
