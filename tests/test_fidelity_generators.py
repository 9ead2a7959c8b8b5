"""The fidelity benchmark's generators write only what a user would (benchmarks/fidelity_toss.py)."""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))

from fidelity_common import Context, home_collision  # noqa: E402
from fidelity_toss import family_pick_toss  # noqa: E402


def _bin_task(position: list[float]) -> dict:
    """Seed 1's toss_container case 7: a 0.306 m bin whose wall the hand at home stands in."""
    return {"cell": "panda", "objects": {"p": {"size": [0.126, 0.091, 0.045], "mass": 0.082, "held_by": "panda"}},
            "fixtures": {"bin": {"kind": "container", "size": [0.306, 0.306, 0.159], "wall": 0.01,
                                 "pose": {"position": position}}},
            "steps": [{"skill": "toss", "robot": "panda", "object": "p",
                       "target": {"position": [position[0], position[1], position[2] + 0.08]}}]}


def test_a_bin_around_the_hand_at_home_is_named_and_one_beside_it_is_not():
    assert home_collision(_bin_task([0.445, 0.213, 0.495])) == "panda/panda_hand_0 <-> bin/wall-x"
    assert home_collision(_bin_task([0.445, 0.6, 0.495])) is None


def test_pick_toss_parcels_stand_on_the_table():
    targets = np.array([[-0.5, 0.5, 0.3], [0.0, -0.8, 0.2], [-0.6, -0.3, 0.25]])
    ctx = Context(targets, np.tile([0.5, 0.0, -1.5], (3, 1)))
    rng = np.random.default_rng(2)
    for _ in range(40):
        obj = family_pick_toss(rng, ctx).task["objects"]["p"]
        x, y = obj["pose"]["position"][:2]
        sx, sy = obj["size"][:2]
        assert 0.3 + sx / 2 < x < 0.7 - sx / 2 and abs(y) < 0.3 - sy / 2
