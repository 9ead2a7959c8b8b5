cell: dual_panda
objects:
  parcel: {size: [0.2, 0.15, 0.1], mass: 0.5, pose: {position: [0.0, 0.0, 0.05]}}
steps:
  - {skill: grab, robots: [left, left], object: parcel}
