"""Robot description of the simulated arm: UR10e-like kinematics, 2F-85-like gripper, wrist camera."""
