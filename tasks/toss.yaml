# One Franka Panda picks three parcels from a table in turn (suction tool) and tosses each into its own
# container; the containers stand at different heights and each toss asks for another landing velocity.
#
# Cell panda (robots/panda.yaml): one arm named `panda`, base at the world origin (z up), standing on the
# parcel table whose top is z = 0. Units: lengths [m], masses [kg], inertia [kg m^2], angles [rad],
# velocities [m/s]. The containers are 0.78-0.90 m from the base; each landing velocity is that of a
# ballistic flight released about 0.45-0.5 m from the base at z = 0.40-0.45 m with 0.9-1.4 m/s
# (below the Panda's 1.7 m/s tool-speed limit).
cell: panda
description: pick and toss three parcels into three containers at different heights

objects:
  small:
    size: [0.10, 0.08, 0.06]            # [m] edge lengths x, y, z
    mass: 0.20                          # [kg]; inertia omitted: uniform box
    pose: {position: [0.45, -0.15, 0.03]}   # [m] centre, resting on the table (half height 0.03)
  medium:
    size: [0.10, 0.08, 0.06]
    mass: 0.30
    inertia: [0.00028, 0.00036, 0.00040]    # [kg m^2] principal moments (non-uniform contents;
                                            # a uniform box would have 0.00025, 0.00034, 0.00041)
    friction: 0.5
    pose: {position: [0.50, 0.0, 0.03], rpy: [0.0, 0.0, 0.3]}   # yawed 0.3 rad
  heavy:
    size: [0.10, 0.08, 0.06]
    mass: 0.45
    restitution: 0.05
    pose: {position: [0.45, 0.15, 0.03]}

fixtures:
  table: {kind: box, size: [0.40, 0.60, 0.02], pose: {position: [0.50, 0.0, -0.01]}}   # top at z = 0
  # open containers, 0.30 x 0.30 x 0.15 m outside, 0.01 m walls; pose = centre of the outer box
  bin_low:  {kind: container, size: [0.30, 0.30, 0.15], wall: 0.01, pose: {position: [0.20, 0.75, -0.20]}}
  bin_mid:  {kind: container, size: [0.30, 0.30, 0.15], pose: {position: [0.20, -0.75, 0.0]}}   # wall: default 0.01
  bin_high: {kind: container, size: [0.30, 0.30, 0.15], pose: {position: [0.75, 0.50, 0.10]}}

steps:
  # Each target is the centre of a container's opening, at its rim height (centre z + 0.075): landing
  # is the instant the CoM descends through that plane (docs/skills.md), before the parcel touches
  # anything, so the measured landing is the free flight's, not a bounce's.
  - {skill: pick, robot: panda, object: small, approach_height: 0.10}     # [m] pre-grasp height
  - skill: toss
    robot: panda
    object: small
    target: {position: [0.20, 0.75, -0.125]}
    landing_velocity: [0.23, 0.87, -3.2]   # [m/s], steep: the low bin's rim is 0.5 m below the release
    tolerance_m: 0.03                      # [m] landing position tolerance
  - {skill: pick, robot: panda, object: medium}
  - skill: toss
    robot: panda
    object: medium
    target: {position: [0.20, -0.75, 0.075]}
    landing_velocity: [0.28, -1.06, -2.5]  # [m/s]
  - {skill: pick, robot: panda, object: heavy}
  - skill: toss
    robot: panda
    object: heavy
    target: {position: [0.75, 0.50, 0.175]}
    landing_velocity: [0.83, 0.55, -2.5]   # [m/s], the flattest throw
    weights: {position: 1000.0, velocity: 2.0}   # eq. 12 weights: favour the landing velocity a little more
    safe_q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]   # [rad] back to home after the last release

planner: {steering: dimit, seed: 7, time_budget_s: 2.0, ik_solutions: 4}
sim: {settle_time_s: 1.0}               # [s] let the last parcel come to rest
