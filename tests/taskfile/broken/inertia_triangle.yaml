cell: panda
objects:
  rod:
    size: [0.3, 0.05, 0.05]
    mass: 0.4
    inertia: [0.001, 0.001, 0.005]    # Ixx + Iyy < Izz: impossible
    pose: {position: [0.5, 0.0, 0.025]}
steps:
  - {skill: pick, robot: panda, object: rod}
