"""PyBullet backend: UR10e-like arm, 2F-85-like gripper, wrist RGB-D camera, scenes and the trial referee."""
