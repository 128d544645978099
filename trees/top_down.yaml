# Top-down (paper §V): VISO-Grasp without V-NBV from a top view. Same as init_view.yaml, except that each
# cycle starts from a fixed top-down view of the workspace instead of the 45 deg view. From above alone the
# lower part of every object is out of sight, so SelectGrasp's floor below the lowest seen point (meant
# for a box on a hidden box, which side views reveal) is off: it forbade every deep grasp (paper-2: 0/5
# at fa84ee3, 5/5 at c10ff3b before the floor).
tree: top_down

parameters:
  view_planning: false
  start_view: top_down
  fallback_view: top_down # the top view stays the only view
  keep_out_of_unseen: false

root:
  include: {file: common.yaml, subtree: FetchTarget}
