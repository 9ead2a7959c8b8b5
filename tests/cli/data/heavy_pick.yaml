# A 15 kg brick on a Panda (payload 3 kg): the planner's torque check (inverse dynamics with the held brick)
# refuses the lift, which needs more than the joints' torque limits even when planned slower; the run fails
# with exit code 1 and a message before anything is simulated. `validate` refuses the brick on the real cell
# (payload check), so this file uses a copy whose payload_kg is overrated.
cell: overrated_panda.yaml
objects:
  brick:
    size: [0.10, 0.08, 0.06]
    mass: 15.0
    pose: {position: [0.45, -0.15, 0.03]}
fixtures:
  table: {kind: box, size: [0.6, 0.8, 0.02], pose: {position: [0.5, 0.0, -0.01]}}
steps:
  - {skill: pick, robot: panda, object: brick}
  - {skill: move, robot: panda, q: [0.6, -0.4, 0.0, -2.2, 0.0, 1.8, 0.8]}
planner: {seed: 0}
sim: {settle_time_s: 0.2}
