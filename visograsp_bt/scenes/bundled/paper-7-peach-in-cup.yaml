# Paper scene (7), Table I: a yellow peach sits in the mouth of a green cup (coverage: its lower part
# is inside the cup), behind a tall blue box (blocking); a white mug, an apple and a box stand around
# the cup. From the 45 deg view the box hides the peach; from above or over the box it is visible.
# The cup is narrower than the peach, so the peach's widest part stands above the rim, where the
# fingers can close on it.
name: paper-7-peach-in-cup
description: Yellow peach in the mouth of a green cup, behind a tall box (coverage + blocking)
target: yellow peach
objects:
  - {label: yellow peach, shape: sphere, size: [0.065, 0.065, 0.065], color: gold, position: [0.05, 0.0, 0.093], mass: 0.15}
  - {label: green cup, shape: cup, size: [0.056, 0.056, 0.07], color: seagreen, position: [0.05, 0.0, 0.036], mass: 0.08}
  - {label: blue box, shape: box, size: [0.05, 0.18, 0.17], color: royalblue, position: [-0.04, 0.0, 0.086], mass: 0.35}
  - {label: white mug, shape: cup, size: [0.08, 0.08, 0.09], color: white, position: [0.05, -0.115, 0.046], mass: 0.1}
  - {label: red apple, shape: sphere, size: [0.075, 0.075, 0.075], color: firebrick, position: [0.05, 0.115, 0.038], mass: 0.15}
  - {label: orange box, shape: box, size: [0.06, 0.2, 0.08], color: darkorange, position: [0.16, 0.0, 0.041], mass: 0.2}
  - {label: yellow banana, shape: ellipsoid, size: [0.17, 0.04, 0.035], color: yellow, position: [-0.05, -0.17, 0.018], rpy_deg: [0, 0, 60], mass: 0.12}
