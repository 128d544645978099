"""Robotiq 2F-85 on a UR controller, through the gripper URCap's ASCII socket (port 63352)."""
