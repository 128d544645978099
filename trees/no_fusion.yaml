# w/o GF (paper §V): VISO-Grasp without RT-UMGF. Same as viso_grasp.yaml, except that the grasp buffer
# holds only the latest frame's grasps (no fusion across views) and a grasp is executed only from the
# next-best view (field stagnation, q* > q_max), never earlier on kappa evidence.
tree: no_fusion

parameters:
  fuse: false
  kappa_max: .inf         # criterion ii can never hold: grasp only at the stagnation point

root:
  include: {file: common.yaml, subtree: FetchTarget}
