"""The behaviour-tree executive: tree files, registry, runner, observers, logs and recordings."""
