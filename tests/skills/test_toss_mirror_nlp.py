"""The mirror-mode release NLP over the first arm's variables (toss_mirror_nlp): well posed, one optimum from
every start, and a multi-start that stops once a second start reaches its best weighted optimum again."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from impactctl.robot import load_robot
from impactctl.sequencer import initial_world
from impactctl.skills import toss_mirror_nlp, toss_nlp
from impactctl.skills.base import SkillContext, WorldState
from impactctl.skills.grab import GrabSkill
from impactctl.skills.mirror import PANDA_MIRROR
from impactctl.skills.toss_release import DISTINCT_TOL, GOOD_TOL_M, ReleaseSolver
from impactctl.spatial import se3_to_matrix
from impactctl.taskfile import parse_taskfile
from impactctl.types import JointState

TASK = """
cell: dual_panda
objects:
  parcel: {size: [0.16, 0.2, 0.10], mass: 0.5, pose: {position: [0.58, 0.0, 0.05]}}
steps:
  - {skill: grab, robots: [left, right], object: parcel}
  - {skill: toss, robots: [left, right], object: parcel, target: {position: [0.80, 0.0, 0.2]}}
"""
TARGET = np.array([0.80, 0.0, 0.2])
V_LAND = np.array([0.3, 0.0, -1.5])  # [m/s]


@pytest.fixture(scope="module")
def held() -> tuple:
    """dual_panda's arms holding the parcel after a grab (mirror images of each other)."""
    cell = load_robot("dual_panda")
    task = parse_taskfile(TASK)
    rng = np.random.default_rng(0)
    grab = GrabSkill().plan(task.steps[0], SkillContext(cell, task, initial_world(task, cell), 0, rng))
    q_l, q_r = grab.via_points[1].candidates[0].split([7, 7])
    obj = grab.objects_after["parcel"]
    T_obj = se3_to_matrix(cell.arms["left"].fk(q_l.q)) @ obj.tool_T_object["left"]
    grasps = {a: np.linalg.inv(se3_to_matrix(cell.arms[a].fk(s.q))) @ T_obj for a, s in (("left", q_l),
                                                                                           ("right", q_r))}
    obj = dataclasses.replace(obj, tool_T_object=grasps)
    world = WorldState(0.0, {"left": JointState(q_l.q), "right": JointState(q_r.q)}, {"parcel": obj})
    return cell, task, world, grasps


def _solve(held: tuple) -> tuple:
    cell, _, world, grasps = held
    arms = [cell.arms["left"], cell.arms["right"]]
    solver = ReleaseSolver(arms)
    current = [world.robots["left"].q, world.robots["right"].q]
    sol = solver.solve(current, np.random.default_rng(0), grasps["left"], TARGET, V_LAND, (1000.0, 0.0, 1.0),
                       np.array([0.002, 0.0015, 0.0025]), None, np.linalg.inv(grasps["right"]),
                       accept=lambda c: None)
    return solver, sol


def test_the_mirrored_candidate_lands_with_the_grasp_held_and_two_starts_suffice(held: tuple) -> None:
    solver, sol = _solve(held)
    (cand,) = sol.candidates
    assert cand.position_error_m <= GOOD_TOL_M
    q1, q2 = np.split(cand.state.q, 2)
    qd1, qd2 = np.split(cand.state.qd, 2)
    np.testing.assert_allclose(q2[:6], PANDA_MIRROR[:6] * q1[:6], atol=1e-12)
    np.testing.assert_allclose(qd2, PANDA_MIRROR * qd1, atol=1e-12)
    right = solver.arms[1]
    grasps = held[3]
    want = cand.object_pose @ np.linalg.inv(grasps["right"])
    np.testing.assert_allclose(se3_to_matrix(right.fk(q2)), want, atol=1e-6)  # the rigid grasp holds
    tw = cand.object_twist
    np.testing.assert_allclose(right.twist(q2, qd2)[3:], tw[3:], atol=1e-6)
    assert abs(cand.object_pose[1, 3]) < 1e-8 and abs(tw[1]) < 1e-8  # in the symmetry plane y = 0
    # the first start's weighted solve and polish; the second start reaches the same weighted optimum: the end
    assert sol.solves == 3


def test_the_mirrored_nlp_is_well_posed_at_its_optimum(held: tuple, monkeypatch: pytest.MonkeyPatch) -> None:
    """The active constraints' Jacobian has full row rank (the 28-variable NLP's has 5 zero singular values
    there), and the polish from the weighted optimum's primal-dual point converges in a few iterations."""
    solver, sol = _solve(held)
    nlp = solver.nlp(False, mirrored=True)
    assert nlp.reduced is not None and nlp.polisher is not None
    x = nlp.reduced.reduce(np.concatenate([np.split(sol.candidates[0].state.q, 2)[0],
                                           np.split(sol.candidates[0].state.qd, 2)[0]]))
    key = solver.key
    kin = toss_nlp.registered_kinematics(key)
    plane = toss_mirror_nlp.mirror_plane_for(key, solver.arms)
    assert plane is not None
    captured: dict = {}

    def grab(name: str, problem: dict, opts: dict) -> ca.Function:
        captured.update(problem)
        return ca.nlpsol(name, "ipopt", problem, opts)

    with monkeypatch.context() as mp:  # the problem's expressions, for its constraint Jacobian
        mp.setattr(toss_mirror_nlp, "ipopt_solver", grab)
        built = toss_mirror_nlp.build_mirrored_nlp(kin, plane, False)
    _, _, world, grasps = held
    params = _params(solver, world, grasps)
    jac = ca.Function("J", [captured["x"], captured["p"]], [ca.jacobian(captured["g"], captured["x"])])
    gfun = ca.Function("g", [captured["x"], captured["p"]], [captured["g"]])
    J, g = np.array(jac(x, params)), np.array(gfun(x, params)).ravel()
    lbg, ubg = built.lbg.copy(), built.ubg.copy()
    lbg[:built.landing_rows] = ubg[:built.landing_rows] = 0.0  # the polish: the landing as an equality
    # active rows, but not the default throw's, which are zero without one (flag 0)
    active = ((np.abs(g - lbg) < 1e-7) | (np.abs(g - ubg) < 1e-7)) & (np.abs(J).max(axis=1) > 0.0)
    assert active.sum() >= 7  # the landing along the plane (1) and the parcel's symmetry (6) at least
    sv = np.linalg.svd(J[active], compute_uv=False)

    assert sv.min() > 1e-3 * sv.max()
    # two starts: the same candidate (within the pool's distinctness tolerance)
    starts = [np.clip(x + d, nlp.reduced.lbx, nlp.reduced.ubx) for d in (0.05, -0.05)]
    results = []
    for x0 in starts:
        full = nlp.reduced.expand(x0, params)
        weighted = toss_nlp.solve(nlp, full, params, exact_position=False)
        polished = toss_nlp.solve(nlp, weighted.x, params, exact_position=True, warm=weighted)
        assert polished.success
        results.append(polished.x)
    assert np.max(np.abs(results[0] - results[1])) < DISTINCT_TOL


def _params(solver: ReleaseSolver, world: WorldState, grasps: dict) -> np.ndarray:
    """The mirrored NLP's parameters of the fixture's toss (as ReleaseSolver.solve packs them)."""
    from impactctl.skills.toss_two_arm import mirror_offset_of

    current = [world.robots["left"].q, world.robots["right"].q]
    T_now = se3_to_matrix(solver.arms[0].fk(current[0])) @ grasps["left"]
    offset = mirror_offset_of(solver.arms, current, TARGET)
    assert offset is not None
    p = toss_nlp.pack_parameters(TARGET, V_LAND, [1000.0, 0.0, 1.0], grasps["left"], [0.002, 0.0015, 0.0025],
                                 np.eye(3), np.linalg.inv(grasps["right"]), T_now[:3, :3], float(T_now[2, 3]),
                                 offset, None, T_now[:3, 3])
    return np.concatenate([p, current[0]])


def test_reduced_variables_expand_to_mirrored_pairs() -> None:
    red = toss_nlp.ReducedVariables(PANDA_MIRROR, -np.ones(14), np.ones(14))
    xr = np.arange(14, dtype=float) / 10.0
    params = np.zeros(toss_nlp.pack_size(2))
    params[toss_nlp.OFFSET] = [0, 0, 0, 0, 0, 0, 0.5]
    x = red.expand(xr, params)
    np.testing.assert_array_equal(red.reduce(x), xr)
    np.testing.assert_array_equal(x[14:21], PANDA_MIRROR * xr[:7] + params[toss_nlp.OFFSET])
    np.testing.assert_array_equal(x[21:], PANDA_MIRROR * xr[7:])


def test_the_two_arm_parameters_sit_where_their_names_say():
    """pack_parameters' layout against the slices the NLP expressions read (toss_nlp.GRASP2_R, ..., OFFSET)."""
    rng = np.random.default_rng(9)
    grasp2 = np.eye(4)
    grasp2[:3, :3] = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    grasp2[:3, 3] = rng.normal(size=3)
    R_cur = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    offset, p_cur = rng.normal(size=7), rng.normal(size=3)
    P = toss_nlp.pack_parameters(np.zeros(3), np.zeros(3), np.ones(3), np.eye(4), np.ones(3), np.eye(3), grasp2, R_cur,
                                 0.25, offset, None, p_cur)
    assert P.size == toss_nlp.pack_size(2)
    assert np.array_equal(P[toss_nlp.GRASP2_R], grasp2[:3, :3].flatten(order="F"))
    assert np.array_equal(P[toss_nlp.GRASP2_P], grasp2[:3, 3])
    assert np.array_equal(P[toss_nlp.CURRENT_R], R_cur.flatten(order="F"))
    assert P[toss_nlp.CURRENT_Z] == 0.25 and P[toss_nlp.MIRROR_FLAG] == 1.0
    assert np.array_equal(P[toss_nlp.OFFSET], offset)
    assert np.array_equal(P[toss_nlp.CURRENT_P], p_cur)


def test_a_default_throw_whose_polish_cannot_land_is_restored_in_mirror_mode(held: tuple,
                                                                             monkeypatch: pytest.MonkeyPatch) -> None:
    """A default throw to a target the arms reach only from closer than its 0.20 m release distance: the
    weighted optimum holds the release at 0.20 m and lands short, the polish stops off the landing, and its
    retry expecting an infeasible problem (toss_mirror_nlp.RESTORE_OPTIONS) lands exactly — a mirrored
    candidate, without the 28-variable search."""
    from impactctl.skills.toss import DEFAULT_THROWS

    cell, _, world, grasps = held
    solves: list[tuple[bool, bool, bool, str]] = []
    plain = toss_nlp.solve

    def recorded(nlp: toss_nlp.TossNLP, x0: np.ndarray, params: np.ndarray, exact_position: bool,
                 warm: toss_nlp.NLPResult | None = None, restore: bool = False) -> toss_nlp.NLPResult:
        res = plain(nlp, x0, params, exact_position, warm, restore)
        solves.append((nlp.reduced is not None, exact_position, restore, res.status))
        return res

    monkeypatch.setattr(toss_nlp, "solve", recorded)
    target = np.array([0.75, 0.0, -0.1])
    solver = ReleaseSolver([cell.arms["left"], cell.arms["right"]])
    sol = solver.solve([world.robots["left"].q, world.robots["right"].q], np.random.default_rng(0), grasps["left"],
                       target, np.zeros(3), (1000.0, 0.0, 1.0), np.array([0.002, 0.0015, 0.0025]), None,
                       np.linalg.inv(grasps["right"]), throw=DEFAULT_THROWS[0], accept=lambda c: None)
    assert all(mirrored for mirrored, *_ in solves)  # no 28-variable solve
    first_polish = next(s for s in solves if s[1] and not s[2])
    assert first_polish[3] == "Maximum_Iterations_Exceeded"
    assert any(restore for _, _, restore, _ in solves)
    (cand,) = sol.candidates
    assert cand.position_error_m <= GOOD_TOL_M
    q1, q2 = np.split(cand.state.q, 2)
    np.testing.assert_allclose(q2[:6], PANDA_MIRROR[:6] * q1[:6], atol=1e-12)
    distance = float(np.linalg.norm(cand.object_pose[:2, 3] - target[:2]))
    assert 0.10 < distance < DEFAULT_THROWS[0].release_distance_m - 0.02  # closer than the throw's 0.20 m
    from impactctl.skills.toss_two_arm import mirror_offset_of

    current = [world.robots["left"].q, world.robots["right"].q]
    T_now = se3_to_matrix(solver.arms[0].fk(current[0])) @ grasps["left"]
    params = np.concatenate([toss_nlp.pack_parameters(
        target, np.zeros(3), [1000.0, 0.0, 1.0], grasps["left"], [0.002, 0.0015, 0.0025], np.eye(3),
        np.linalg.inv(grasps["right"]), T_now[:3, :3], float(T_now[2, 3]),
        mirror_offset_of(solver.arms, current, target), DEFAULT_THROWS[0], T_now[:3, 3]), current[0]])
    qd1, qd2 = np.split(cand.state.qd, 2)
    x = np.concatenate([q1, qd1, q2, qd2])
    assert toss_nlp.violated_rows(solver.nlp(False, mirrored=True), x, params) == {5}  # the release distance only
