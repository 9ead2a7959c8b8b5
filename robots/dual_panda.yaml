# Two Franka Panda arms side by side, 0.9 m apart, both facing +x over a shared work area in front of them:
#   left  at y = +0.45 m, right at y = -0.45 m, bases at z = 0 (on a table whose top is z = 0), no yaw.
# A parcel at about x = 0.45-0.6 m, y = 0 is in front of both: the right arm can push it along +x (box),
# and both arms can press pads on its +-y faces (grab) with the tools pointing sideways, a well-conditioned
# posture (facing arms would have to point their tools radially outwards, next to the Panda's joint 4-6
# limits). Fingers are locked closed (0.0 m). Limits: the Franka FCI datasheet (also payload_kg: 3 kg).
name: dual_panda
summary: Two Franka Panda arms side by side, 0.9 m apart, facing a shared work area.
arms:
  left:
    urdf: panda_description/urdf/panda.urdf     # relative to example-robot-data's share/example-robot-data/robots
    srdf: panda_description/srdf/panda.srdf
    base: {position: [0.0, 0.45, 0.0], rpy: [0.0, 0.0, 0.0]}
    tool_frame: panda_hand_tcp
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
    payload_kg: 3.0                              # [kg] rated payload (Franka datasheet)
  right:
    urdf: panda_description/urdf/panda.urdf
    srdf: panda_description/srdf/panda.srdf
    base: {position: [0.0, -0.45, 0.0], rpy: [0.0, 0.0, 0.0]}
    tool_frame: panda_hand_tcp
    tool_offset: {position: [0.0, 0.0, 0.0095], rpy: [0.0, 0.0, 0.0]}   # [m] the closed fingertips' face: pad, pusher, suction
    home: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
    locked_joints: {panda_finger_joint1: 0.0, panda_finger_joint2: 0.0}
    limits:
      velocity: [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]
      acceleration: [15, 7.5, 10, 12.5, 15, 20, 20]
      jerk: [7500, 3750, 5000, 6250, 7500, 10000, 10000]
      torque: [87, 87, 87, 87, 12, 12, 12]
      ee_linear_velocity: 1.7
      ee_angular_velocity: 2.5
    payload_kg: 3.0
arm_arm_collision: true          # check every left link against every right link (and held objects)
