"""TGV-Planner (paper §IV-C): spatial relations, grasp-order rules, V-NBV field, view motion (numpy)."""
