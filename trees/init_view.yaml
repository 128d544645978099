# Init view (paper §V): VISO-Grasp without V-NBV. Same as viso_grasp.yaml, except that the camera stays
# at the initial 45 deg view: High occluders never move the camera, the view counts as final at once,
# and the removal order is asked when no grasp there is good enough. The recovery is the same (another
# object of the ranked removal order), except that there is no other view to look from.
tree: init_view

parameters:
  view_planning: false
  fallback_view: initial  # the 45 deg view stays the only view

root:
  include: {file: common.yaml, subtree: FetchTarget}
