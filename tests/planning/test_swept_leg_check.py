"""The swept leg check (impactctl.robot.swept, impactctl.planning.validity.leg_collision): its displacement
bound holds, and it finds exactly the first 1 ms sample a sample-by-sample scan refuses."""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from impactctl.planning.validity import SweptCollisionModel, leg_collision
from impactctl.robot import load_robot
from impactctl.robot.collision import AttachedObject, BoxGeometry, CollisionChecker, ContainerGeometry
from impactctl.steering.trajectory import Segment, Trajectory

ARMS = ("left", "right")


class _PlainChecker:
    """The same checker without the swept certificate: leg_collision falls back to checking every sample."""

    def __init__(self, checker: CollisionChecker) -> None:
        self._c = checker

    def is_valid(self, q: Any) -> bool:
        return self._c.is_valid(q)

    def first_collision(self, q: Any) -> str | None:
        return self._c.first_collision(q)


@pytest.fixture(scope="module")
def dual():
    return load_robot("dual_panda")


@pytest.fixture(scope="module")
def scene(dual) -> CollisionChecker:
    """Two arms over a table and a bin, a box standing between them, a parcel held by the left arm."""
    table = BoxGeometry("table", np.array([0.43, 0.80, 0.02]), pin.SE3(np.eye(3), np.array([0.44, 0.0, -0.01])))
    bin_ = ContainerGeometry("bin", np.array([0.40, 0.40, 0.20]), 0.01, pin.SE3(np.eye(3), np.array([0.86, 0.0, -0.2])))
    box = BoxGeometry("box", np.array([0.12, 0.12, 0.3]), pin.SE3(np.eye(3), np.array([0.5, 0.0, 0.15])))
    held = AttachedObject("parcel", np.array([0.1, 0.2, 0.16]), "left", pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.1])))
    return CollisionChecker(dual, arm_names=list(ARMS), fixtures=[table, bin_], objects=[box, held], margin=0.005,
                            ground_z=-0.02)


def _line(q0: np.ndarray, q1: np.ndarray, duration: float) -> Trajectory:
    zero = np.zeros_like(q0)
    coeffs = np.stack([q0, (q1 - q0) / duration, zero, zero], axis=-1)[None]
    return Trajectory((Segment(np.array([0.0, duration]), coeffs),))


def test_the_displacement_bound_holds_for_every_geometry(dual, scene):
    """Eq. (1): no point of any geometry (its local AABB's corners) moves more than the bound says."""
    rng = np.random.default_rng(3)
    model, geom = scene.model, scene.geometry
    data, gdata = model.createData(), pin.GeometryData(geom)
    corners = []
    for obj in geom.geometryObjects:
        g = obj.geometry.clone()
        g.computeLocalAABB()
        lo, hi = np.asarray(g.aabb_local.min_), np.asarray(g.aabb_local.max_)
        corners.append(np.array([[(hi if b >> i & 1 else lo)[i] for i in range(3)] for b in range(8)]))
    home = dual.home(list(ARMS))
    worst = 0.0
    for _ in range(40):
        qa = home + rng.normal(0.0, 0.6, 14)
        qb = qa + rng.normal(0.0, rng.choice([0.01, 0.2]), 14)
        bound = scene.displacement_bounds(np.stack([qa, qb]))[:, 1]  # per arm
        moved = []
        for q in (qa, qb):
            pin.updateGeometryPlacements(model, data, geom, gdata, scene._full(q).copy())
            moved.append([(gdata.oMg[k].rotation @ c.T).T + gdata.oMg[k].translation
                          for k, c in enumerate(corners)])
        for k, obj in enumerate(geom.geometryObjects):
            owner = scene._owner[k][1]
            if owner not in ARMS or obj.parentJoint == 0:
                continue
            d = float(np.linalg.norm(moved[1][k] - moved[0][k], axis=1).max())
            limit = bound[ARMS.index(owner)]
            assert d <= limit + 1e-12
            worst = max(worst, d / limit)
    assert worst > 0.2  # the bound is conservative, not vacuous


def test_the_swept_check_finds_the_same_first_collision_as_every_sample(dual, scene):
    assert isinstance(scene, SweptCollisionModel)
    rng = np.random.default_rng(11)
    home = dual.home(list(ARMS))
    plain = _PlainChecker(scene)
    outcomes = {"clear": 0, "collides": 0}
    for _ in range(60):
        q0 = home + rng.normal(0.0, 0.25, 14)
        q1 = q0 + rng.normal(0.0, 0.5, 14)
        traj = _line(q0, q1, float(rng.uniform(0.2, 1.5)))
        swept, each = leg_collision(traj, scene), leg_collision(traj, plain)
        assert (swept is None) == (each is None)
        if each is not None:
            assert swept is not None
            assert swept.time_s == each.time_s
            assert swept.what == each.what
            np.testing.assert_array_equal(swept.q, each.q)
        outcomes["clear" if each is None else "collides"] += 1
    assert outcomes["clear"] >= 15 and outcomes["collides"] >= 15  # both cases are exercised


def test_the_swept_check_reports_a_joint_limit_first_when_it_comes_first(dual, scene):
    home = dual.home(list(ARMS))
    q1 = home.copy()
    q1[0] = scene.limits.q_max[0] + 0.5  # leaves the limit half-way, nothing collides before
    hit = leg_collision(_line(home, q1, 1.0), scene)
    each = leg_collision(_line(home, q1, 1.0), _PlainChecker(scene))
    assert hit is not None and each is not None
    assert hit.time_s == each.time_s
    assert hit.what.startswith("joint limit")


def _fresh(scene: CollisionChecker) -> CollisionChecker:
    """A checker of the same world built anew (its own geometry data, never switched)."""
    return CollisionChecker(scene.cell, arm_names=list(scene.arm_names), fixtures=scene.fixtures,
                                  objects=[*scene._free, *scene._attached], margin=scene.margin,
                                  ground_z=scene.ground_z)


def test_certificates_at_alternating_clearances_answer_as_fresh_ones(dual, scene):
    """The certificates and the validity queries share one geometry data, its margins switched per query: every
    certificate answers as a fresh checker's first certificate at that clearance, every validity query (plain,
    by rows, naming the pair) as a fresh checker that never certified anything, and every pair's margin is the
    checker's + c (2 c for two moving geometries) during a certificate, the checker's own after a query."""
    rng = np.random.default_rng(3)
    lim = dual.limits(list(ARMS))
    Q = rng.uniform(lim.q_min, lim.q_max, (40, lim.q_min.size))
    clearances = [0.02, 0.005, 0.02, 0.00125, 0.005]
    answers = {c: [_fresh(scene).is_clear_by(q, c) for q in Q] for c in set(clearances)}
    plain = _fresh(scene)
    valid = [plain.is_valid(q) for q in Q]
    named = [plain.first_collision(q) for q in Q]
    assert any(answers[0.02]) and not all(answers[0.02])  # the poses tell clear from not clear
    assert answers[0.02] != answers[0.00125]
    assert answers[0.02] != valid  # the certificate is stricter than the plain check
    checker = _fresh(scene)
    pairs = checker.geometry.collisionPairs
    objs = checker.geometry.geometryObjects  # both arms are planned: every arm link off the base moves, and the parcel
    moves = [checker._owner[k][0] in ("arm", "held") and objs[k].parentJoint != 0 for k in range(len(objs))]
    moving = [moves[cp.first] and moves[cp.second] for cp in pairs]
    for c in clearances:
        assert [checker.is_clear_by(q, c) for q in Q] == answers[c]
        margins = [r.security_margin for r in checker.geom_data.collisionRequests]
        assert margins == [checker.margin + (2.0 if b else 1.0) * c for b in moving]
        assert [checker.is_valid(q) for q in Q] == valid
        assert [r.security_margin for r in checker.geom_data.collisionRequests] == [checker.margin] * len(pairs)
        checker.is_clear_by(Q[0], c)
        assert checker.first_invalid_row(Q) == next((k for k, ok in enumerate(valid) if not ok), None)
        checker.is_clear_by(Q[0], c)
        assert [checker.first_collision(q) for q in Q] == named


def test_every_pair_of_a_one_arm_checker_gets_its_margin(dual, scene):
    """A checker planning one arm keeps the other arm's own pairs (static: both geometries held still): they too
    are checked at the checker's margin, and at margin + c during a certificate."""
    checker = CollisionChecker(dual, arm_names=["left"], fixtures=scene.fixtures, objects=[*scene._free,
                               *scene._attached], fixed_arms={"right": dual.arms["right"].home}, margin=0.005,
                               ground_z=-0.02)
    objs, pairs = checker.geometry.geometryObjects, checker.geometry.collisionPairs
    moves = [checker._owner[k][0] in ("arm", "held") and checker._owner[k][1] == "left" and objs[k].parentJoint != 0
             for k in range(len(objs))]
    assert len(pairs) > checker.n_pairs  # the held-still arm's own pairs are there
    q = dual.arms["left"].home
    for c in (0.02, 0.005):
        checker.is_clear_by(q, c)
        assert [r.security_margin for r in checker.geom_data.collisionRequests] == [
            0.005 + (2.0 if moves[cp.first] and moves[cp.second] else 1.0) * c for cp in pairs]
        assert checker.is_valid(q)
        assert [r.security_margin for r in checker.geom_data.collisionRequests] == [0.005] * len(pairs)


def test_a_leg_checked_before_against_the_same_world_is_not_checked_again(dual, scene, monkeypatch):
    """The checker's memo of leg checks: the same samples against the same geometry (the checker or a view of it)
    answer as before without a collision query; another world (a view whose held objects changed) checks anew."""
    from impactctl.robot import swept

    queries = []
    real = swept.SweptBound.is_clear_by

    def counted(self: swept.SweptBound, q: np.ndarray, clearance: float) -> bool:
        queries.append(clearance)
        return real(self, q, clearance)

    monkeypatch.setattr(swept.SweptBound, "is_clear_by", counted)
    checker = _fresh(scene)
    home = dual.home(list(ARMS))
    rng = np.random.default_rng(5)
    legs = [_line(home, home + rng.uniform(-0.6, 0.6, home.size), 0.8) for _ in range(6)]
    first = [leg_collision(leg, checker) for leg in legs]
    n_first = len(queries)
    assert n_first > 0 and any(h is None for h in first) and any(h is not None for h in first)
    def seen(hit: Any) -> tuple | None:
        return None if hit is None else (hit.time_s, hit.what, hit.q.tobytes())

    view = checker.view()
    again = [seen(leg_collision(leg, c)) for leg in legs for c in (checker, view)]
    assert len(queries) == n_first  # answered from the memo
    assert again == [seen(h) for h in first for _ in range(2)]
    view.set_attached([])  # the parcel let go: another world
    anew = [seen(leg_collision(leg, view)) for leg in legs]
    assert len(queries) > n_first
    assert anew == [seen(leg_collision(leg, _PlainChecker(view))) for leg in legs]
    assert anew != [seen(h) for h in first]  # the parcel made a difference


def test_the_leg_memo_keys_are_digests_of_the_samples_and_the_last_states_are_dropped_with_the_cache():
    """The checked-legs memo holds 32 bytes per leg (not its samples), equal samples give one key and another
    shape another; clear_checker_cache drops tracking_states' last trajectory."""
    import numpy as np

    from impactctl.planning import validity
    from impactctl.planning.world_model import clear_checker_cache

    times = np.arange(5) * 1e-3
    Q = np.arange(35, dtype=float).reshape(5, 7)
    key = validity._samples_key(times, Q)
    assert len(key) == 32 and key == validity._samples_key(times.copy(), Q.copy())
    assert key != validity._samples_key(times, Q.reshape(7, 5))
    assert key != validity._samples_key(times + 1e-3, Q)
    validity._LAST_STATES[:] = [(object(), 1e-3, None)]
    clear_checker_cache()
    assert validity._LAST_STATES == []
