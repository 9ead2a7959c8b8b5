cell: panda
objects:
  parcel: {size: [0.1, 0.1, 0.1], mass: 0.3
steps:
  - {skill: pick, robot: panda, object: parcel}
