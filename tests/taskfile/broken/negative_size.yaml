cell: panda
objects:
  parcel:
    size: [0.2, -0.1, 0.1]
    mass: 0.0
    pose: {position: [0.5, 0.0, 0.05]}
steps:
  - {skill: pick, robot: panda, object: parcel}
