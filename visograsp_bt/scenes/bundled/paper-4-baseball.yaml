# Paper scene (4), Table I: a baseball sits in a pocket of packed objects: a tea box in front
# (blocking the 45 deg view), a can and a cup on its sides and a box behind, more objects around.
# From the initial view only the top of the ball shows; from above it is exposed.
name: paper-4-baseball
description: Baseball packed between a tea box, a can, a cup and a box (packed, blocking)
target: baseball
objects:
  - {label: baseball, shape: sphere, size: [0.074, 0.074, 0.074], color: white, position: [0.05, 0.0, 0.038], mass: 0.145}
  - {label: tea box, shape: box, size: [0.06, 0.15, 0.115], color: seagreen, position: [-0.025, 0.0, 0.0585], mass: 0.25}
  - {label: green can, shape: cylinder, size: [0.066, 0.066, 0.12], color: limegreen, position: [0.05, 0.078, 0.061], mass: 0.3}
  - {label: orange cup, shape: cup, size: [0.08, 0.08, 0.095], color: darkorange, position: [0.05, -0.083, 0.0485], mass: 0.1}
  - {label: purple box, shape: box, size: [0.06, 0.18, 0.10], color: purple, position: [0.125, 0.0, 0.051], mass: 0.25}
  - {label: red ball, shape: sphere, size: [0.06, 0.06, 0.06], color: red, position: [-0.03, 0.12, 0.031], mass: 0.05}
  - {label: yellow box, shape: box, size: [0.12, 0.05, 0.06], color: gold, position: [-0.03, -0.13, 0.031], rpy_deg: [0, 0, 70], mass: 0.12}
