cell: panda
objects:
  parcel: {size: [0.1, 0.1, 0.1], mass: 0.3, pose: {position: [0.5, 0.0, 0.05]}}
steps:
  - {skill: toss, robot: panda, object: parcel, target: {position: [0.0, 0.8, 0.0]}}
