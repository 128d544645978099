"""Eye-in-hand calibration of the wrist camera with a ChArUco board (plain numpy and OpenCV).

``charuco``: the board and its detection; ``board_pose``: the board pose in one image; ``diversity``: is a
pose set rich enough; ``solve``: ``cv2.calibrateHandEye`` with every method and the residuals;
``planner``: views that look at the board from well-spread orientations; ``session``: the procedure on
anything that implements :mod:`drivers.protocols` (simulated or real arm and camera).
"""
