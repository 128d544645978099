"""py_trees leaves: thin adapters between the blackboard and the algorithms and drivers."""
