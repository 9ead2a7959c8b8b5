cell: panda
objects:
  parcel: {size: [0.1, 0.1, 0.1], mass: 0.3, held_by: panda}
steps:
  - skill: toss
    robot: panda
    object: parcel
    target: {position: [0.0, 0.8, 0.0]}
    landing_velocity: [0.0, 1.0, 0.5]
