"""pickstation's Drake model files (robot, gripper, scene, scenarios), installed as data."""
