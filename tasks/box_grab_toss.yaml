# The paper's combined scenario (sec. VII-E), non-stop: the right arm boxes a parcel (tilts it onto its
# side with one impact), the left arm picks a second parcel with its suction tool and tosses it into a
# bin, then both arms grab the boxed parcel (simultaneous impacts on opposite faces), squeeze and lift it.
# Every step starts from the state the previous one ended in; no arm stops between its skills.
#
# Differs from the paper's sequence in one point: the paper also tosses the grabbed parcel with both arms.
# That two-arm toss is implemented (`toss` with `robots: [left, right]`) but no release state found here
# can be reached by a carry within the Panda's joint acceleration limits yet (see docs/skills.md), so the
# toss in this file is a one-arm toss of a second parcel.
#
# Cell dual_panda (robots/dual_panda.yaml): `left` at y = +0.45 m and `right` at y = -0.45 m, side by side,
# both facing +x, bases at z = 0 on a table whose top is z = 0. Units: lengths [m], masses [kg],
# angles [rad], linear velocities [m/s], joint velocities [rad/s]. Poses: position [m] + rpy [rad].
cell: dual_panda
description: box a parcel, toss another into a bin, grab the boxed one with two arms - non-stop

objects:
  parcel:
    size: [0.10, 0.20, 0.16]            # [m] edge lengths x (along the push), y (between the pads), z
    mass: 0.5                           # [kg]; inertia omitted: uniform box
    friction: 0.6
    restitution: 0.1
    # resting on the table in front of the arms; the right arm pushes its -x face along +x
    pose: {position: [0.45, -0.05, 0.08], rpy: [0.0, 0.0, 0.0]}
  small:
    size: [0.08, 0.08, 0.06]            # [m]
    mass: 0.2                           # [kg]
    pose: {position: [0.35, 0.30, 0.03]}   # [m] in front of the left arm

fixtures:
  table: {kind: box, size: [0.50, 0.80, 0.02], pose: {position: [0.50, 0.0, -0.01]}}   # top at z = 0
  # an open bin to the left of the table, its rim at z = 0 (pose = centre of the outer box)
  bin:
    kind: container
    size: [0.30, 0.30, 0.15]            # [m] outer size
    wall: 0.01                          # [m] wall and floor thickness
    pose: {position: [0.55, 0.75, -0.075]}

steps:
  # 1. box: the right arm hits the parcel's -x face and tilts it 90 deg about its far bottom edge (x = 0.50),
  #    so it ends lying on its former +x face, 0.10 m high
  - {skill: box, robot: right, object: parcel, tilt: 1.5708, push_direction: [1.0, 0.0]}
  # 2. pick: the left arm attaches the small parcel by its top face (suction)
  - {skill: pick, robot: left, object: small}
  # 3. toss: ... and throws it into the bin: its CoM must cross the rim plane (z = 0) at the bin's centre
  - skill: toss
    robot: left
    object: small
    target: {position: [0.55, 0.75, 0.0]}
    landing_velocity: [0.3, 0.9, -2.5]  # [m/s] desired CoM velocity there (vz < 0: descending)
    tolerance_m: 0.03                   # [m]
  # 4. grab: both arms hit the boxed parcel's two +-y faces at the same instant at 0.2 m/s along the face
  #    normals, then squeeze (20 N each) and lift it 0.1 m
  - {skill: grab, robots: [left, right], object: parcel, impact_velocity: 0.2, squeeze_force: 20.0, lift_height: 0.10}

planner: {steering: dimit, seed: 0, time_budget_s: 2.0}   # or steering: ruckig (jerk-limited)
controller: {kp: 400.0, kd: 40.0}                         # [1/s^2], [1/s]; runs at 1000 Hz
sim: {settle_time_s: 1.5}                                 # [s] simulated after the last step
