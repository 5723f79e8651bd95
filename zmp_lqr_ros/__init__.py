"""Closed-form ZMP tracking LQR for walking robots, with ROS 2 nodes."""
