# Paper scene (6), Table I: three cups stacked upside down into a tower; the purple cup is at the
# bottom (coverage from above: the top-down view sees only the green cup), and a wooden block in
# front hides it from the 45 deg view (blocking). A can, a box and a ball stand around the tower.
name: paper-6-purple-cup
description: Purple cup at the bottom of an upside-down stack of cups, behind a block (coverage + blocking)
target: purple cup
objects:
  - {label: purple cup, shape: cup, size: [0.07, 0.07, 0.09], color: purple, position: [0.05, 0.0, 0.046], rpy_deg: [180, 0, 0], mass: 0.08}
  - {label: blue cup, shape: cup, size: [0.07, 0.07, 0.09], color: royalblue, position: [0.05, 0.0, 0.137], rpy_deg: [180, 0, 0], mass: 0.08}
  - {label: green cup, shape: cup, size: [0.07, 0.07, 0.09], color: limegreen, position: [0.05, 0.0, 0.228], rpy_deg: [180, 0, 0], mass: 0.08}
  - {label: wooden block, shape: box, size: [0.05, 0.16, 0.12], color: burlywood, position: [-0.045, 0.0, 0.061], mass: 0.3}
  - {label: red can, shape: cylinder, size: [0.066, 0.066, 0.12], color: red, position: [0.05, 0.095, 0.061], mass: 0.3}
  - {label: yellow box, shape: box, size: [0.06, 0.10, 0.08], color: gold, position: [0.05, -0.12, 0.041], mass: 0.15}
  - {label: tennis ball, shape: sphere, size: [0.067, 0.067, 0.067], color: greenyellow, position: [0.14, 0.03, 0.034], mass: 0.058}
