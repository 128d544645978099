# Paper scene (2), Table I: a jello box lies flat behind a standing cracker box (blocking) under a
# sponge (pile). A mustard bottle, an apple, a mug and a tin crowd it from the sides and behind. From
# the initial 45 deg view the cracker box hides the jello box; seen from the top a part would show.
name: paper-2-jello-box
description: Jello box lying behind a cracker box, a sponge on top (pile, blocking)
target: jello box
objects:
  - {label: jello box, shape: box, size: [0.085, 0.065, 0.035], color: red, position: [0.05, 0.0, 0.0185], mass: 0.1}
  - {label: yellow sponge, shape: box, size: [0.07, 0.10, 0.03], color: yellow, position: [0.07, 0.02, 0.052], rpy_deg: [0, 0, 20], mass: 0.02}
  - {label: cracker box, shape: box, size: [0.06, 0.16, 0.18], color: gold, position: [-0.035, 0.0, 0.091], mass: 0.4}
  - {label: mustard bottle, shape: cylinder, size: [0.055, 0.055, 0.16], color: goldenrod, position: [-0.03, -0.12, 0.081], mass: 0.3}
  - {label: red apple, shape: sphere, size: [0.075, 0.075, 0.075], color: firebrick, position: [0.05, 0.105, 0.038], mass: 0.15}
  - {label: blue mug, shape: cup, size: [0.08, 0.08, 0.09], color: royalblue, position: [0.05, -0.105, 0.046], mass: 0.1}
  - {label: tuna tin, shape: cylinder, size: [0.08, 0.08, 0.035], color: silver, position: [0.165, -0.06, 0.018], mass: 0.17}
  - {label: green box, shape: box, size: [0.05, 0.12, 0.09], color: seagreen, position: [0.165, 0.085, 0.046], rpy_deg: [0, 0, 15], mass: 0.12}
