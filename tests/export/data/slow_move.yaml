# A single jerk-limited joint move with the slow cell: exportable to a real Panda.
cell: slow_panda.yaml
steps:
  - {skill: move, robot: panda, q: [0.3, -0.6, 0.1, -2.2, 0.0, 1.7, 0.8]}
planner: {steering: ruckig, seed: 1}
