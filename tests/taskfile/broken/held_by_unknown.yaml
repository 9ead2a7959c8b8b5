cell: dual_panda
objects:
  parcel: {size: [0.2, 0.15, 0.1], mass: 0.5, held_by: middle}
steps:
  - {skill: toss, robot: left, object: parcel, target: {position: [0.8, 0.0, 0.0]}}
