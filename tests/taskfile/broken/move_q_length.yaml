cell: panda
steps:
  - skill: move
    robot: panda
    q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571]
