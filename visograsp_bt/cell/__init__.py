"""A robot cell: the files that describe one physical set-up (devices, frames, limits, calibration)."""
