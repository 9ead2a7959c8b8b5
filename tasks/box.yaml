# Boxing (paper sec. VI): one impact tilts a resting parcel by 90 deg about its far bottom edge.
#
# Cell panda: one arm `panda` at the world origin on a table whose top is z = 0. The parcel stands
# 0.62 m in front of the base; the push goes along +x (away from the base), so it pivots about its
# bottom edge at x = 0.68 m and ends lying on its former -x face. Units: [m], [kg], [kg m^2], [rad].
# (Closer to the base, e.g. at 0.5 m, the arm cannot move its pad with the face's post-impact velocity
# and the step is refused.)
cell: panda
description: tilt one tall parcel onto its side with a single impact

objects:
  parcel:
    size: [0.12, 0.20, 0.20]            # [m] x (along the push), y, z (tall: it tips before it slides)
    mass: 0.40                          # [kg]
    friction: 0.6                       # parcel-table friction; keeps the bottom edge from slipping
    restitution: 0.1
    pose: {position: [0.62, 0.0, 0.10]} # [m] centre = CoM, resting on the table

fixtures:
  table: {kind: box, size: [0.50, 0.60, 0.02], pose: {position: [0.60, 0.0, -0.01]}}   # x 0.35..0.85 m

steps:
  - skill: box
    robot: panda
    object: parcel
    tilt: 1.5708                        # [rad] rotation about the far bottom edge
    push_direction: [1.0, 0.0]          # world xy direction of the push (here the default, stated)
    impact_height_ratio: 0.75           # impact at 0.75 x the face height (0.15 m above the table)
    energy_margin: 0.15                 # 15 % more kinetic energy than eq. 17's minimum
