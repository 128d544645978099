# w/o GF (paper §V): VISO-Grasp without RT-UMGF. Same as viso_grasp.yaml, except that the grasp buffer
# holds only the latest frame's grasps (no fusion across views) and a grasp is executed only from a
# final view (the next-best view, or a view with nothing to plan, q* > q_max), never earlier on kappa
# evidence: criterion ii is switched off.
tree: no_fusion

parameters:
  fuse: false
  kappa_criterion: false  # criterion ii never holds: grasp only at a final view

root:
  include: {file: common.yaml, subtree: FetchTarget}
