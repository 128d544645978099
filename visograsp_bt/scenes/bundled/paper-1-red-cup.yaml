# Paper scene (1), Table I: the red cup stands behind a wooden block (blocking) with a tennis ball
# lying in its mouth (coverage: the ball must be removed first). Packed distractors left and right,
# an apple and a lying box behind. From the initial 45 deg view (robot side, -x) the block hides the
# cup's body and the ball its opening; only the back of its rim shows.
name: paper-1-red-cup
description: Red cup under a tennis ball, behind a wooden block (packed, blocking + coverage)
target: red cup
objects:
  - {label: red cup, shape: cup, size: [0.058, 0.058, 0.09], color: red, position: [0.04, 0.0, 0.046], mass: 0.06}
  - {label: tennis ball, shape: sphere, size: [0.067, 0.067, 0.067], color: greenyellow, position: [0.04, 0.0, 0.114], mass: 0.058}
  - {label: wooden block, shape: box, size: [0.05, 0.14, 0.12], color: burlywood, position: [-0.03, 0.0, 0.061], mass: 0.35}
  - {label: blue box, shape: box, size: [0.06, 0.06, 0.12], color: royalblue, position: [0.04, 0.10, 0.061], mass: 0.2}
  - {label: yellow can, shape: cylinder, size: [0.066, 0.066, 0.12], color: gold, position: [0.04, -0.10, 0.061], mass: 0.3}
  - {label: green apple, shape: sphere, size: [0.075, 0.075, 0.075], color: yellowgreen, position: [0.13, 0.06, 0.038], mass: 0.15}
  - {label: orange box, shape: box, size: [0.15, 0.06, 0.05], color: darkorange, position: [0.14, -0.06, 0.026], rpy_deg: [0, 0, 80], mass: 0.15}
  - {label: white mug, shape: cup, size: [0.08, 0.08, 0.09], color: white, position: [-0.03, 0.15, 0.046], mass: 0.1}
  - {label: purple ball, shape: sphere, size: [0.06, 0.06, 0.06], color: darkviolet, position: [-0.02, -0.15, 0.031], mass: 0.05}
