# Plain reaching with one Franka Panda (cell panda, base at the world origin): joint targets, a target
# passed *through* with a joint velocity (the next step starts from that moving state), a tool pose,
# and back home. Units: joint positions [rad], joint velocities [rad/s], positions [m], angles [rad].
cell: panda
description: reach joint and pose targets, one of them on the fly

steps:
  - skill: move
    robot: panda
    label: ready-left
    q: [0.6, -0.4, 0.0, -2.2, 0.0, 1.8, 0.8]
  - skill: move
    robot: panda
    label: sweep (moving through)
    q: [-0.2, -0.3, 0.1, -2.0, 0.1, 1.7, 0.6]
    qd: [-0.8, 0.2, 0.0, 0.3, 0.0, -0.2, 0.0]   # [rad/s] joint velocity at the target (|qd| < limits)
  - skill: move
    robot: panda
    label: above-table
    pose: {position: [0.45, -0.20, 0.30], rpy: [3.14159, 0.0, 0.0]}   # tool z axis pointing down
  - skill: move
    robot: panda
    label: home
    q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]

planner: {steering: ruckig, seed: 3}    # jerk-limited steering for this one
