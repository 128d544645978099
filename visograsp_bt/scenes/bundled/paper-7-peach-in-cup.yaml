# Paper scene (7), Table I: a yellow peach lies inside a green cup (coverage), behind a blue box
# (blocking); a white mug, an apple and a box crowd the cup. From the 45 deg view nothing or a sliver
# of the peach shows over the cup's rim; from above it is visible.
name: paper-7-peach-in-cup
description: Yellow peach inside a green cup, behind a box (coverage + blocking)
target: yellow peach
objects:
  - {label: yellow peach, shape: sphere, size: [0.065, 0.065, 0.065], color: gold, position: [0.05, 0.0, 0.040], mass: 0.15}
  - {label: green cup, shape: cup, size: [0.08, 0.08, 0.10], color: seagreen, position: [0.05, 0.0, 0.051], mass: 0.1}
  - {label: blue box, shape: box, size: [0.06, 0.16, 0.08], color: royalblue, position: [-0.02, 0.0, 0.041], mass: 0.25}
  - {label: white mug, shape: cup, size: [0.08, 0.08, 0.09], color: white, position: [0.05, -0.09, 0.046], mass: 0.1}
  - {label: red apple, shape: sphere, size: [0.075, 0.075, 0.075], color: firebrick, position: [0.05, 0.09, 0.038], mass: 0.15}
  - {label: orange box, shape: box, size: [0.06, 0.2, 0.08], color: darkorange, position: [0.13, 0.0, 0.041], mass: 0.2}
  - {label: yellow banana, shape: ellipsoid, size: [0.17, 0.04, 0.035], color: yellow, position: [-0.04, -0.15, 0.018], rpy_deg: [0, 0, 60], mass: 0.12}
