"""Kinematics, collision checking, motion planning, time parameterization and execution."""
