"""TGV-Planner (paper §IV-C): spatial relations, grasp-order rules, V-NBV field and view motion (pure numpy)."""
