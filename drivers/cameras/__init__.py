"""Wrist RGB-D cameras: Orbbec Femto Mega (pyorbbecsdk2) and Intel RealSense D4xx (pyrealsense2)."""
