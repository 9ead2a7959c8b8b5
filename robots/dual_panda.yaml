# Two Franka Panda arms facing each other across a 0.9 m work area centred on the world origin:
#   left  at y = +0.45 m, yawed -90 deg, so its x axis (its "front") points along world -y;
#   right at y = -0.45 m, yawed +90 deg, so its x axis points along world +y.
# Both bases stand at z = 0 (e.g. on a table whose top is z = 0). A parcel at the origin on that table
# is 0.45 m in front of each base, well inside both workspaces; at `home` the two tool points are
# 0.29 m apart at z = 0.49 m. Fingers are locked closed (0.0 m). Limits: DESIGN.md sec. 5.
name: dual_panda
summary: Two Franka Panda arms facing each other across a 0.9 m work area.
arms:
  left:
    urdf: panda_description/urdf/panda.urdf     # relative to example-robot-data's share/example-robot-data/robots
    srdf: panda_description/srdf/panda.srdf
    base: {position: [0.0, 0.45, 0.0], rpy: [0.0, 0.0, -1.5707963267948966]}
    tool_frame: panda_hand_tcp
    tool_offset: {position: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
    home: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
    locked_joints: {panda_finger_joint1: 0.0, panda_finger_joint2: 0.0}   # [m] fingers closed
    limits:
      velocity: [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]           # [rad/s]
      acceleration: [15, 7.5, 10, 12.5, 15, 20, 20]                      # [rad/s^2]
      jerk: [7500, 3750, 5000, 6250, 7500, 10000, 10000]                 # [rad/s^3]
      torque: [87, 87, 87, 87, 12, 12, 12]                               # [N m]
      ee_linear_velocity: 1.7                                            # [m/s]
      ee_angular_velocity: 2.5                                           # [rad/s]
  right:
    urdf: panda_description/urdf/panda.urdf
    srdf: panda_description/srdf/panda.srdf
    base: {position: [0.0, -0.45, 0.0], rpy: [0.0, 0.0, 1.5707963267948966]}
    tool_frame: panda_hand_tcp
    tool_offset: {position: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
    home: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
    locked_joints: {panda_finger_joint1: 0.0, panda_finger_joint2: 0.0}
    limits:
      velocity: [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]
      acceleration: [15, 7.5, 10, 12.5, 15, 20, 20]
      jerk: [7500, 3750, 5000, 6250, 7500, 10000, 10000]
      torque: [87, 87, 87, 87, 12, 12, 12]
      ee_linear_velocity: 1.7
      ee_angular_velocity: 2.5
arm_arm_collision: true          # check every left link against every right link (and held objects)
