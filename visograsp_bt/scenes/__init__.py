"""Scene files: schema, bundled paper scenes, seeded random scenes."""
