# Paper scene (8), Table I: a tennis ball lies inside one of three cups standing in a row (coverage);
# the red cup holding it stands in the middle, behind a low wooden block. From the 45 deg view the
# ball is hidden by the cup's wall; only looking into the cup reveals it.
name: paper-8-ball-in-cup
description: Tennis ball inside a red cup among other cups, behind a block (coverage)
target: tennis ball
objects:
  - {label: tennis ball, shape: sphere, size: [0.067, 0.067, 0.067], color: greenyellow, position: [0.05, 0.0, 0.041], mass: 0.058}
  - {label: red cup, shape: cup, size: [0.08, 0.08, 0.10], color: red, position: [0.05, 0.0, 0.051], mass: 0.1}
  - {label: blue cup, shape: cup, size: [0.08, 0.08, 0.10], color: royalblue, position: [0.05, -0.09, 0.051], mass: 0.1}
  - {label: green cup, shape: cup, size: [0.08, 0.08, 0.10], color: seagreen, position: [0.05, 0.09, 0.051], mass: 0.1}
  - {label: wooden block, shape: box, size: [0.05, 0.2, 0.08], color: burlywood, position: [-0.02, 0.0, 0.041], mass: 0.3}
  - {label: baseball, shape: sphere, size: [0.074, 0.074, 0.074], color: white, position: [0.14, 0.05, 0.038], mass: 0.145}
  - {label: purple box, shape: box, size: [0.14, 0.06, 0.05], color: purple, position: [0.17, -0.07, 0.026], rpy_deg: [0, 0, 10], mass: 0.15}
