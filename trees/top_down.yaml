# Top-down (paper §V): VISO-Grasp without V-NBV from a top view. Same as init_view.yaml, except that each
# cycle starts from a fixed top-down view of the workspace instead of the 45 deg view.
tree: top_down

parameters:
  view_planning: false
  start_view: top_down
  fallback_view: top_down # the top view stays the only view

root:
  include: {file: common.yaml, subtree: FetchTarget}
