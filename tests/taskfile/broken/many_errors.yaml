cell: panda
objects:
  parcel:
    size: [0.1, 0.1]
    mass: 0.3
    pose: {position: [0.5, 0.0, 0.05]}
    held_by: panda
stepz: []
steps:
  - {skill: pick, robot: panda, object: parcel, approach_height: -0.1}
  - {skill: move, robot: panda}
  - 42
