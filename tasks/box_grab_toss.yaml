# The paper's combined scenario (sec. VII-D): the right arm boxes a parcel (tilts it onto its side with
# one impact), both arms grab it (simultaneous impacts on opposite faces) and toss it together into a
# container, then both arms move back home.
#
# Cell dual_panda (robots/dual_panda.yaml): `left` at y = +0.45 m facing -y, `right` at y = -0.45 m facing
# +y, both bases at z = 0 on a table whose top is z = 0. Units: lengths [m], masses [kg], inertia [kg m^2],
# angles [rad], linear velocities [m/s], joint velocities [rad/s]. Poses: position [m] + rpy [rad].
cell: dual_panda
description: box, grab and toss one parcel with two arms, then go home

objects:
  parcel:
    size: [0.20, 0.10, 0.16]            # [m] edge lengths x, y (along the push), z (taller than deep: it tips)
    mass: 0.5                           # [kg]
    inertia: [0.00148, 0.00273, 0.00208]  # [kg m^2] principal moments about the CoM (uniform box)
    friction: 0.6
    restitution: 0.1
    # resting on the table, 0.40 m in front of the right arm's base (its CoM is 0.08 m above the top)
    pose: {position: [0.0, -0.05, 0.08], rpy: [0.0, 0.0, 0.0]}

fixtures:
  # the work table between the arms (top at z = 0); it stops 0.1 m short of each base
  table: {kind: box, size: [0.50, 0.50, 0.02], pose: {position: [0.0, 0.0, -0.01]}}
  # an open container 0.80 m in front of the cell centre, standing 0.2 m lower (floor at z = -0.20);
  # 0.88 m from each base
  bin:
    kind: container
    size: [0.40, 0.40, 0.20]            # [m] outer size; the pose is the centre of the outer box
    wall: 0.01                          # [m] wall and floor thickness
    pose: {position: [0.80, 0.0, -0.10]}

steps:
  # 1. box: the right arm pushes the parcel along +y (away from its base) and tilts it 90 deg about the
  #    far bottom edge (y = 0), so it ends lying on its former +y face: 0.10 m high, 0.16 m along y
  - {skill: box, robot: right, object: parcel, tilt: 1.5708}
  # 2. grab: both arms hit the two opposite (+-y) faces at the same instant at 0.2 m/s along the face
  #    normals, then squeeze (20 N each) and lift 0.1 m
  - {skill: grab, robots: [left, right], object: parcel, impact_velocity: 0.2, squeeze_force: 20.0, lift_height: 0.10}
  # 3. toss: both arms swing the parcel towards +x and release it together; it must land in the bin
  #    (CoM descending through z = -0.10) with the velocity of a ballistic flight released at about
  #    (0.35, 0, 0.35) m with 1.4 m/s
  - skill: toss
    robots: [left, right]
    object: parcel
    target: {position: [0.80, 0.0, -0.10]}
    landing_velocity: [1.2, 0.0, -3.0]  # [m/s] desired CoM velocity at landing (vz < 0: descending)
    tolerance_m: 0.05                   # [m] the bin's inside is 0.38 m wide
  # 4. both arms back home (left's 7 joints, then right's 7) [rad], at rest
  - skill: move
    robots: [left, right]
    q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785,
        0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]

planner: {steering: dimit, seed: 0, time_budget_s: 2.0}   # or steering: ruckig (jerk-limited)
controller: {kp: 400.0, kd: 40.0}                         # [1/s^2], [1/s]; runs at 1000 Hz
sim: {settle_time_s: 1.5}                                 # [s] simulated after the last step
