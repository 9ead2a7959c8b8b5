# The paper's combined scenario (sec. VII-E), in one non-stop run: the right arm boxes a parcel (tilts it
# onto its side with one impact), both arms grab it (simultaneous impacts on opposite faces), squeeze and
# lift it, toss it together into a bin, and go home. Every step starts from the state the previous one
# ended in; no arm stops between its skills.
#
# Cell dual_panda (robots/dual_panda.yaml): `left` at y = +0.45 m and `right` at y = -0.45 m, side by side,
# both facing +x, bases at z = 0 on a table whose top is z = 0. The two arms are mirror images about y = 0,
# and the parcel and the bin lie on that plane: the grab and the two-arm toss use mirrored arm motions
# (docs/skills.md, "mirror mode"). Units: lengths [m], masses [kg], angles [rad], linear velocities [m/s],
# joint velocities [rad/s]. Poses: position [m] + rpy [rad].
cell: dual_panda
description: box, grab and toss one parcel with two arms, then go home - non-stop

objects:
  parcel:
    size: [0.10, 0.20, 0.16]            # [m] edge lengths x (along the push), y (between the pads), z
    mass: 0.5                           # [kg]; inertia omitted: uniform box
    friction: 0.6
    restitution: 0.1
    # resting on the table in front of the arms; the right arm pushes its -x face along +x
    pose: {position: [0.45, 0.0, 0.08], rpy: [0.0, 0.0, 0.0]}

fixtures:
  table: {kind: box, size: [0.43, 0.80, 0.02], pose: {position: [0.44, 0.0, -0.01]}}   # top at z = 0, x 0.225..0.655
  # an open bin just beyond the table, its rim at z = -0.10 (pose = centre of the outer box)
  bin:
    kind: container
    size: [0.40, 0.40, 0.20]            # [m] outer size
    wall: 0.01                          # [m] wall and floor thickness
    pose: {position: [0.86, 0.0, -0.20]}

steps:
  # 1. box: the right arm hits the parcel's -x face and tilts it 90 deg about its far bottom edge (x = 0.50),
  #    so it ends lying on its former +x face, 0.10 m high
  - {skill: box, robot: right, object: parcel, tilt: 1.5708, push_direction: [1.0, 0.0]}
  # 2. grab: both arms hit its two +-y faces at the same instant at 0.2 m/s along the face normals, then
  #    squeeze (20 N each) and lift it 0.1 m
  - {skill: grab, robots: [left, right], object: parcel, impact_velocity: 0.2, squeeze_force: 20.0, lift_height: 0.10}
  # 3. toss: both arms swing it towards +x and let go together; its CoM must cross the bin's rim plane
  #    (z = -0.10) at x = 0.82 m with the given velocity
  - skill: toss
    robots: [left, right]
    object: parcel
    target: {position: [0.82, 0.0, -0.10]}
    landing_velocity: [0.15, 0.0, -2.7]  # [m/s] desired CoM velocity there (vz < 0: descending)
    tolerance_m: 0.03                   # [m] the bin's inside is 0.38 m wide
  # 4. both arms home (left's 7 joints, then right's 7) [rad], at rest
  - skill: move
    robots: [left, right]
    q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785,
        0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]

planner: {steering: dimit, seed: 0, time_budget_s: 2.0}   # or steering: ruckig (jerk-limited)
controller: {kp: 400.0, kd: 40.0}                         # [1/s^2], [1/s]; runs at 1000 Hz
sim: {settle_time_s: 1.5}                                 # [s] simulated after the last step
