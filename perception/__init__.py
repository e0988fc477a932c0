"""Sensor data to grasps: RGBD frames, grasp types, gripper geometry, detectors, evaluation."""

from perception.errors import InvalidGripperSpecError, PerceptionError
from perception.gripper import GRIPPER_PRESETS, GripperSpec, robotiq_2f85, robotiq_2f140

__all__ = [
    "GRIPPER_PRESETS",
    "GripperSpec",
    "InvalidGripperSpecError",
    "PerceptionError",
    "robotiq_2f85",
    "robotiq_2f140",
]
