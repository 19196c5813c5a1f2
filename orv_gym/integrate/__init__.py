"""The integrators of the one state vector: ``fast`` (compiled ROS2 loops) and ``reference`` (scipy Radau)."""
