# One Panda with slow planning limits (well inside the FCI limits, torque rate ≈ inertia x jerk included):
# what a plan for a real robot may be planned with. Units: [rad/s], [rad/s^2], [rad/s^3], [N m], [m/s], [rad/s].
name: slow_panda
summary: One Franka Panda planned with slow limits, for real-robot exports.
arms:
  panda:
    urdf: panda_description/urdf/panda.urdf
    srdf: panda_description/srdf/panda.srdf
    tool_frame: panda_hand_tcp
    payload_kg: 3.0                              # [kg] rated payload
    home: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
    locked_joints: {panda_finger_joint1: 0.0, panda_finger_joint2: 0.0}
    limits:
      velocity: [0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5]
      acceleration: [1, 1, 1, 1, 1, 1, 1]
      jerk: [20, 20, 20, 20, 20, 20, 20]
      torque: [87, 87, 87, 87, 12, 12, 12]
      ee_linear_velocity: 1.7
      ee_angular_velocity: 2.5
