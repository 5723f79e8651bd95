"""State estimation: the pelvis, feet and COM from the IMU and leg odometry."""
