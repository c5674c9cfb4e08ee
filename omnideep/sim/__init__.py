"""The indoor world simulator: buildings, appearance, robot, sensors, trajectories."""
