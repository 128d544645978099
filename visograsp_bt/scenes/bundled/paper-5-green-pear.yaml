# Paper scene (5), Table I: a green pear lies on its side behind a brown box (blocking), wedged
# between an apple and an orange, a lemon and a peach around it (pile of fruit). The box hides all
# but the top of the pear from the initial 45 deg view.
name: paper-5-green-pear
description: Green pear lying behind a box among other fruit (pile, blocking)
target: green pear
objects:
  - {label: green pear, shape: ellipsoid, size: [0.065, 0.065, 0.10], color: yellowgreen, position: [0.06, 0.0, 0.0335], rpy_deg: [90, 0, 0], mass: 0.18}
  - {label: brown box, shape: box, size: [0.07, 0.18, 0.15], color: sienna, position: [-0.02, 0.0, 0.076], mass: 0.35}
  - {label: red apple, shape: sphere, size: [0.075, 0.075, 0.075], color: firebrick, position: [0.06, 0.09, 0.038], mass: 0.15}
  - {label: orange, shape: sphere, size: [0.07, 0.07, 0.07], color: darkorange, position: [0.06, -0.086, 0.036], mass: 0.14}
  - {label: yellow lemon, shape: ellipsoid, size: [0.07, 0.05, 0.05], color: gold, position: [0.16, 0.0, 0.026], mass: 0.09}
  - {label: pink peach, shape: sphere, size: [0.065, 0.065, 0.065], color: salmon, position: [0.16, 0.085, 0.033], mass: 0.13}
  - {label: white bowl, shape: bowl, size: [0.15, 0.15, 0.06], color: white, position: [-0.04, 0.16, 0.031], mass: 0.2}
