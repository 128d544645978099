"""Contact-grasp generators, RT-UMGF multi-view grasp fusion and grasp poses (paper §IV-D)."""
