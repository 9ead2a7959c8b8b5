cell: panda
objects:
  parcel: {size: [0.1, 0.1, 0.1], mass: 0.3, pose: {position: [0.5, 0.0, 0.05]}}
steps:
  - {skill: pick, robot: panda, object: box1}
