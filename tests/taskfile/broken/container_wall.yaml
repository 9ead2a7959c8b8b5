cell: panda
fixtures:
  bin: {kind: container, size: [0.3, 0.1, 0.2], wall: 0.06, pose: {position: [0.0, 0.7, 0.0]}}
  table: {kind: box, size: [0.5, 0.5, 0.02], wall: 0.01, pose: {position: [0.5, 0.0, -0.01]}}
steps:
  - {skill: move, robot: panda, q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]}
