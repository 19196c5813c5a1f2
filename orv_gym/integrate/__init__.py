"""The two integrators of the one state vector: ``fast`` (compiled ROS2) and ``reference`` (scipy Radau)."""
