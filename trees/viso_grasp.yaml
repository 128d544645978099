# VISO-Grasp (the paper's strategy, §IV): observe every tick (AMOV3D, grasp generation, RT-UMGF fusion);
# if the target is not found, the VLM names the object that most likely hides it and that becomes the
# focus; a focus Below something -> grasp that first; High occluders -> follow the V-NBV field (once
# per object between grasp attempts) until the execution criteria hold (q* > q_max and kappa* >
# kappa_max) or it stagnates; at the final view grasp when q* > q_max and the grasp is executable.
# Otherwise recover: remove what blocks the best approach, or look at the same object from the
# top-down fallback view (or back from the start view), or take the next object of the VLM's ranked
# removal order, never repeating what failed (an object that failed twice waits until something else
# is removed). After every grasp, return to the initial 45 deg view and re-plan; stop when the target
# is held.
# The cycle itself lives in common.yaml (FetchTarget); the ablations change only its parameters.
tree: viso_grasp

root:
  include: {file: common.yaml, subtree: FetchTarget}
