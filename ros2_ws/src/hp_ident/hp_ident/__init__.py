"""Strut identification from vehicle telemetry (pure: no ROS imports; see README "Identification")."""
