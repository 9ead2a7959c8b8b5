"""The pads' contact counts and forces (SimWorld._read_tools): one lookup per run of a manifold's points, the
same sums as a point-by-point pass, bit for bit."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from impactctl.sim.world import ArmHandle, SimWorld


def _point_by_point(world: SimWorld, points: tuple) -> tuple[dict, dict]:
    """The plain pass: every point classified on its own, its force added to its pair's sum in order."""
    pads = {h.body: (name, set(h.pad_links)) for name, h in world.arms.items()}
    names = world._names
    counts: dict = {}
    forces: dict = {}
    for pt in points:
        key = None
        if pt[1] in pads and pt[3] in pads[pt[1]][1] and pt[2] in names:
            key = (pads[pt[1]][0], names[pt[2]])
        elif pt[2] in pads and pt[4] in pads[pt[2]][1] and pt[1] in names:
            key = (pads[pt[2]][0], names[pt[1]])
        if key is not None:
            counts[key] = counts.get(key, 0) + 1
            forces[key] = forces.get(key, 0) + pt[9]
    return counts, forces


def _world() -> SimWorld:
    world = SimWorld(SimpleNamespace(TORQUE_CONTROL=1), -1, 1e-3)  # (no client: the points are given)
    world.arms = {"left": ArmHandle("left", 1, list(range(7)), 6, (7, 8, 9)),
                  "right": ArmHandle("right", 2, list(range(7)), 6, (7, 8, 9))}
    world.objects = {"parcel": 5, "box": 6}
    world._names = {5: "parcel", 6: "box"}
    return world


def _point(a: int, b: int, link_a: int, link_b: int, force: float) -> tuple:
    return (0, a, b, link_a, link_b, (0.0,) * 3, (0.0,) * 3, (0.0, 0.0, 1.0), -1e-4, force, 0.0, (1.0, 0.0, 0.0),
            0.0, (0.0, 1.0, 0.0))


def test_pad_contacts_match_the_point_by_point_pass_bit_for_bit() -> None:
    rng = np.random.default_rng(3)
    # (body A, body B, link A, link B): pads as A and as B, a non-pad link, the table (4) and two objects, and the
    # same pair's manifolds (hand and fingers) in separate runs
    manifolds = [(1, 5, 8, -1), (5, 2, -1, 9), (4, 5, -1, -1), (1, 5, 9, -1), (1, 5, 3, -1), (2, 5, 7, -1),
                 (1, 6, 8, -1), (2, 1, 8, 8), (6, 2, -1, 8), (1, 5, 7, -1)]
    world = _world()
    for tick in range(200):
        points = []
        for _ in range(int(rng.integers(0, 8))):
            ident = manifolds[int(rng.integers(len(manifolds)))]
            points += [_point(*ident, float(f)) for f in rng.exponential(20.0, int(rng.integers(1, 5)))]
        world._points, world._tool_counts = tuple(points), None
        world._read_tools()
        counts, forces = _point_by_point(world, tuple(points))
        assert world._tool_counts == counts, tick
        assert world._pad_forces.keys() == forces.keys(), tick
        for key, total in forces.items():
            assert np.float64(world._pad_forces[key]).tobytes() == np.float64(total).tobytes(), (tick, key)
        assert world.tool_contacts("left", "parcel") == counts.get(("left", "parcel"), 0)
        assert world.tool_normal_force("right", "parcel") == float(forces.get(("right", "parcel"), 0.0))
