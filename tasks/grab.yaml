# Dual-arm impact grab (paper sec. V): both arms hit opposite faces of a resting parcel at the same
# instant, squeeze it and lift it.
#
# Cell dual_panda: `left` at y = +0.45 m and `right` at y = -0.45 m, side by side, both facing +x, bases at
# z = 0 on the table top. The parcel sits in front of both, midway; the pads meet its +y and -y faces
# (0.20 m apart) with the tools pointing sideways. Units: [m], [kg], [kg m^2], [m/s], [N].
cell: dual_panda
description: grab a parcel with two simultaneous impacts and lift it

objects:
  parcel:
    size: [0.25, 0.20, 0.12]            # [m] x, y (between the pads), z
    mass: 0.8                           # [kg]; inertia: uniform box
    friction: 0.7                       # pad-parcel friction carries the weight while lifted
    pose: {position: [0.55, 0.0, 0.06]} # [m] resting on the table in front of both arms (half height 0.06)

fixtures:
  table: {kind: box, size: [0.50, 0.80, 0.02], pose: {position: [0.50, 0.0, -0.01]}}  # top at z = 0

steps:
  - skill: grab
    robots: [left, right]
    object: parcel
    axis: y                             # contact the faces normal to the parcel's y axis
    impact_velocity: 0.15               # [m/s] each pad along its face normal at impact
    squeeze_force: 25.0                 # [N] per pad while holding (2 x 25 N x 0.7 > 0.8 kg x 9.81)
    lift_height: 0.15                   # [m]
