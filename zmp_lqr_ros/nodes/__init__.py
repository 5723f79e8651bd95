"""ROS 2 nodes: thin glue between messages and the pure core."""
