# Small end-to-end case: one arm picks one parcel and tosses it into a bin (about 3 s simulated).
cell: panda
objects:
  small:
    size: [0.10, 0.08, 0.06]
    mass: 0.20
    pose: {position: [0.45, -0.15, 0.03]}
fixtures:
  table: {kind: box, size: [0.60, 0.80, 0.02], pose: {position: [0.50, 0.0, -0.01]}}
  bin: {kind: container, size: [0.30, 0.30, 0.15], pose: {position: [0.20, -0.75, 0.0]}}
steps:
  - {skill: pick, robot: panda, object: small}
  - skill: toss
    robot: panda
    object: small
    target: {position: [0.20, -0.75, 0.075]}
    landing_velocity: [0.28, -1.06, -2.5]
planner: {seed: 1}
sim: {settle_time_s: 0.3}
