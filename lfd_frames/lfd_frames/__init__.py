"""Coordinate frame detection for demonstration segments (Niekum 2013 Ch. 4.4.3): core library and ROS service node."""
