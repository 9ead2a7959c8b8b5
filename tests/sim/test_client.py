"""One headless PyBullet client per process (impactctl.sim.pybullet_): reused, emptied, never shared."""

from __future__ import annotations

import numpy as np
from simkit import CosineMove, simple_plan, task_text

from impactctl.sim.runner import run_sequence
from impactctl.sim.world import build_world
from impactctl.taskfile import parse_taskfile


def test_a_closed_worlds_client_is_reused_empty(panda_cell):
    """The next world gets the closed world's client, holding only its own bodies (the ground, the arm)."""
    task = parse_taskfile(task_text("panda"))
    with build_world(task, panda_cell) as first:
        client, bodies = first.client, first.p.getNumBodies(physicsClientId=first.client)
        extra = first.p.createMultiBody(1.0, first.p.createCollisionShape(first.p.GEOM_SPHERE, radius=0.1,
                                                                          physicsClientId=client),
                                        physicsClientId=client)
        assert extra == bodies
    assert first.client == -1
    with build_world(task, panda_cell) as second:
        assert second.client == client
        assert second.p.getNumBodies(physicsClientId=client) == bodies


def test_worlds_open_at_once_have_their_own_clients(panda_cell):
    task = parse_taskfile(task_text("panda"))
    with build_world(task, panda_cell) as a, build_world(task, panda_cell) as b:
        assert a.client != b.client
        q = panda_cell.arms["panda"].home + 0.1
        a.set_arm_state("panda", q)
        assert np.allclose(a.read_arm("panda")[0], q) and not np.allclose(b.read_arm("panda")[0], q)


def test_a_reused_client_simulates_exactly_as_a_new_one(panda_cell):
    """Two runs of the same plan, the second on the first one's client: bit for bit the same results."""
    task = parse_taskfile(task_text("panda"))
    q0 = panda_cell.arms["panda"].home
    plan = simple_plan(panda_cell, {"panda": CosineMove(q0, [0.3] * 7, [3.0] * 7, 0.5)})
    with build_world(task, panda_cell):  # holds a client: the first run below connects a new one
        fresh = run_sequence(task, panda_cell, plan)
    reused = run_sequence(task, panda_cell, plan)
    assert fresh.steps[0].tracking == reused.steps[0].tracking
    assert fresh.ticks == reused.ticks
