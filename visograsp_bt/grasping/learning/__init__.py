"""Training of the learned grasp generator: data shards, per-point targets, training loop, calibration."""
