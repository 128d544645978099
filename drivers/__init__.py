"""The world behind protocols: simulated (PyBullet) and, later, hardware backends."""
