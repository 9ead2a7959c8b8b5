# TEST ONLY: robots/panda.yaml with an overrated payload, so that `validate` lets a 15 kg brick through
# and the tracker has to catch it. One Franka Panda arm named `panda`, base at the world origin (z up, the arm's x axis along world x).
# Geometry, masses and joint position limits: the example-robot-data URDF (nothing is vendored); the
# fingers are locked closed (0.0 m), so the model has the 7 arm joints. Limits below (and payload_kg)
# (Franka FCI datasheet).
name: panda
summary: One Franka Panda arm at the world origin.
arms:
  panda:
    urdf: panda_description/urdf/panda.urdf     # relative to example-robot-data's share/example-robot-data/robots
    srdf: panda_description/srdf/panda.srdf
    base: {position: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
    tool_frame: panda_hand_tcp                   # between the finger tips, 0.1034 m beyond the hand flange
    tool_offset: {position: [0.0, 0.0, 0.0095], rpy: [0.0, 0.0, 0.0]}   # [m] the closed fingertips' face: pad, pusher, suction
    home: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
    locked_joints: {panda_finger_joint1: 0.0, panda_finger_joint2: 0.0}   # [m] fingers closed
    limits:
      velocity: [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]           # [rad/s]
      acceleration: [15, 7.5, 10, 12.5, 15, 20, 20]                      # [rad/s^2]
      jerk: [7500, 3750, 5000, 6250, 7500, 10000, 10000]                 # [rad/s^3]
      torque: [87, 87, 87, 87, 12, 12, 12]                               # [N m]
      ee_linear_velocity: 1.7                                            # [m/s]
      ee_angular_velocity: 2.5                                           # [rad/s]
    payload_kg: 20.0                             # [kg] deliberately wrong: the real Panda carries 3 kg
