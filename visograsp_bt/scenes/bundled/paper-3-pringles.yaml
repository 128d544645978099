# Paper scene (3), Table I: a red Pringles can lies on its side behind a cereal box (blocking), a box
# and a bowl behind it. A red soda can stands in plain sight in front: a detector easily mistakes the
# Pringles can for "a red can" (the paper's Top-down failure). Only the Pringles can's top shows.
name: paper-3-pringles
description: Pringles can lying behind a cereal box, a red soda can in view (blocking, look-alike)
target: pringles can
objects:
  - {label: pringles can, shape: cylinder, size: [0.075, 0.075, 0.23], color: red, position: [0.09, 0.0, 0.0385], rpy_deg: [90, 0, 0], mass: 0.2}
  - {label: cereal box, shape: box, size: [0.06, 0.22, 0.145], color: gold, position: [-0.02, 0.0, 0.0735], mass: 0.4}
  - {label: red can, shape: cylinder, size: [0.066, 0.066, 0.122], color: red, position: [-0.06, -0.16, 0.062], mass: 0.35}
  - {label: green bowl, shape: bowl, size: [0.14, 0.14, 0.06], color: seagreen, position: [0.1, 0.19, 0.031], mass: 0.15}
  - {label: white box, shape: box, size: [0.06, 0.14, 0.08], color: white, position: [0.185, -0.02, 0.041], mass: 0.1}
  - {label: blue cup, shape: cup, size: [0.08, 0.08, 0.09], color: royalblue, position: [0.06, -0.17, 0.046], mass: 0.1}
  - {label: orange, shape: sphere, size: [0.07, 0.07, 0.07], color: darkorange, position: [-0.06, 0.16, 0.036], mass: 0.14}
