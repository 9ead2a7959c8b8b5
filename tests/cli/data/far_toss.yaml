# A landing target beyond the tossing workspace of one Panda (but within the cheap validate-time bound).
cell: panda
objects:
  small:
    size: [0.10, 0.08, 0.06]
    mass: 0.20
    held_by: panda
steps:
  - skill: toss
    robot: panda
    object: small
    target: {position: [1.9, 0.0, 0.0]}
planner: {seed: 0}
