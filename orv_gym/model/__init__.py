"""The physical model: pure functions of the muscle, valves, arm and power unit, and the
system right-hand side that assembles them into one state vector."""
