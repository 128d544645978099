# Paper scene (8), Table I: a tennis ball sits in the mouth of the red cup, the middle one of three
# cups in a row (coverage: its lower part is inside the cup), behind a tall wooden block (blocking).
# From the 45 deg view the block hides the ball; looking over the block reveals it in the cup. The
# cup is narrower than the ball, so the ball's widest part stands above the rim where the fingers
# can close on it (a ball deep inside an 8 cm cup leaves no room for the fingers of a 2F-85).
name: paper-8-ball-in-cup
description: Tennis ball in the mouth of a red cup among other cups, behind a tall block (coverage + blocking)
target: tennis ball
objects:
  - {label: tennis ball, shape: sphere, size: [0.067, 0.067, 0.067], color: greenyellow, position: [0.05, 0.0, 0.094], mass: 0.058}
  - {label: red cup, shape: cup, size: [0.058, 0.058, 0.07], color: red, position: [0.05, 0.0, 0.036], mass: 0.08}
  - {label: blue cup, shape: cup, size: [0.08, 0.08, 0.10], color: royalblue, position: [0.05, -0.115, 0.051], mass: 0.1}
  - {label: green cup, shape: cup, size: [0.08, 0.08, 0.10], color: seagreen, position: [0.05, 0.115, 0.051], mass: 0.1}
  - {label: wooden block, shape: box, size: [0.05, 0.2, 0.18], color: burlywood, position: [-0.04, 0.0, 0.091], mass: 0.4}
  - {label: baseball, shape: sphere, size: [0.074, 0.074, 0.074], color: white, position: [0.17, 0.07, 0.038], mass: 0.145}
  - {label: purple box, shape: box, size: [0.14, 0.06, 0.05], color: purple, position: [0.19, -0.08, 0.026], rpy_deg: [0, 0, 10], mass: 0.15}
