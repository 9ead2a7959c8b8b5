cell: panda
objects:
  parcel: {size: [0.1, 0.1, 0.1], mass: 0.3, held_by: panda}
steps:
  - {skill: tos, robot: panda, object: parcel, target: {position: [0.0, 0.8, 0.0]}}
