"""Kinodynamic bidirectional RRT with go-to-time steering (paper sec. III, Algorithm 1).

A forward tree grows from the start state (possibly moving) and a backward tree from the goal states
(alternative IK solutions of one via-point, all roots of that tree). Each iteration samples a state,
steers into the first tree from its nearest node (go-to time), and -- when that edge is valid -- into
the second tree; a sample added to both trees closes a start -> goal path whose cost (its duration) is
recorded. The trees swap roles each iteration (Algorithm 1, lines 31-32). The search is anytime: it
keeps the cheapest path, then shortcutting (:mod:`impactctl.planning.shortcut`) shortens it.
"""

from __future__ import annotations

import math
import operator
import time
from collections.abc import Callable

import numpy as np

from impactctl.errors import PlanningError
from impactctl.planning.lazy import Rollback, check_edge_prefix
from impactctl.planning.options import PlannerOptions
from impactctl.planning.result import PlanResult, PlanStatus
from impactctl.planning.retime import jerk_steer, retime_jerk_limited
from impactctl.planning.shortcut import shortcut
from impactctl.planning.tree import Tree
from impactctl.planning.validity import edge_scan, row_scan
from impactctl.steering import dimit
from impactctl.steering.trajectory import Segment, Trajectory
from impactctl.types import JointLimits, JointState

#: Tolerance on limits when accepting start and goal states (rounding of upstream computations).
STATE_TOL = 1e-9
#: Node capacity the trees start with (then doubled as needed): most queries end with a few dozen nodes.
INITIAL_NODES = 64


def _stall_after_first(opt: PlannerOptions, it_first: int) -> int | None:
    """Iterations without improvement after which the tree search stops, once the first solution came
    at iteration ``it_first``: ``stall_fraction`` of the iterations that solution took, at least one and
    at most ``stall_iterations`` (an anytime budget relative to the effort of the first solution)."""
    if opt.stall_iterations is None or opt.stall_fraction is None:
        return opt.stall_iterations
    return min(opt.stall_iterations, max(1, math.ceil(opt.stall_fraction * it_first)))


class BiRRT:
    """Kinodynamic BiRRT planner (Algorithm 1) for one robot or a stacked joint space.

    Args:
        limits: Joint limits (q, v, a; j for ``steering="ruckig"``).
        is_valid: Configuration validity check ``q -> bool`` (collisions, any callable).
        options: :class:`PlannerOptions`.
    """

    def __init__(self, limits: JointLimits, is_valid: Callable[[np.ndarray], bool],
                 options: PlannerOptions = PlannerOptions()) -> None:
        if not isinstance(limits, JointLimits):
            raise PlanningError("limits must be a JointLimits value")
        if not callable(is_valid):
            raise PlanningError("is_valid must be a callable q -> bool")
        if not isinstance(options, PlannerOptions):
            raise PlanningError("options must be a PlannerOptions value")
        if options.steering == "ruckig" and limits.j_max is None:
            raise PlanningError("steering='ruckig' needs jerk limits", hint="set JointLimits.j_max")
        self.limits = limits
        self.is_valid = is_valid
        self._scan_rows = row_scan(is_valid)
        self.options = options
        self._v_bound = float(limits.v_max.max())
        self._checks = 0  # validity checks made (the planner's unit of effort)
        self._deferred = 0  # check points of tree edges deferred and not checked yet (count as effort)
        self._offset = 0  # effort of checks not (or once more) made: refused edges known, iterations done again
        self._refused: dict[bytes, int] = {}  # edges refused by deferred checks -> their eager check count
        # start and goal acceptance bounds (q_min, q_max, v_max, a_max with STATE_TOL) as floats
        self._state_bounds = [(limits.q_min - STATE_TOL).tolist(), (limits.q_max + STATE_TOL).tolist(),
                              (limits.v_max * (1.0 + STATE_TOL)).tolist(), (limits.a_max * (1.0 + STATE_TOL)).tolist()]
        # per-joint (q_min, q_max, v_max, 2 a_max) as floats, for the sampled velocities' bounds
        self._sample_bounds = [limits.q_min.tolist(), limits.q_max.tolist(), limits.v_max.tolist(),
                               (2.0 * limits.a_max).tolist()]

    # ----------------------------------------------------------------------------------------- checks
    def _valid(self, q: np.ndarray) -> bool:
        self._checks += 1
        return bool(self.is_valid(np.asarray(q, dtype=float)))

    def _scan(self, Q: np.ndarray) -> int | None:
        """The first row of Q that ``is_valid`` refuses (rows in order, none after it), counting the checks."""
        k = self._scan_rows(Q)
        self._checks += Q.shape[0] if k is None else k + 1
        return k

    def _in_limits(self, s: JointState) -> bool:
        lo, hi, v, a = self._state_bounds
        return (all(map(operator.ge, s.q.tolist(), lo)) and all(map(operator.le, s.q.tolist(), hi))
                and all(abs(x) <= b for x, b in zip(s.qd.tolist(), v, strict=True))
                and (s.qdd is None or all(abs(x) <= b for x, b in zip(s.qdd.tolist(), a, strict=True))))

    def _check_dof(self, name: str, s: object) -> None:
        if not isinstance(s, JointState):
            raise PlanningError(f"{name} must be a JointState, got {type(s).__name__}")
        if s.dof != self.limits.dof:
            raise PlanningError(f"{name} has {s.dof} joints, the limits have {self.limits.dof}")

    def edge_valid(self, segment: Segment) -> bool:
        """Configuration validity along ``segment`` at ``options.edge_resolution_rad``."""
        return edge_scan(segment, self._scan, self.options.edge_resolution_rad, self._v_bound) is None

    @staticmethod
    def _edge_key(tree: Tree, node: int, forward: bool, q: np.ndarray, qd: np.ndarray) -> bytes:
        """The edge between tree node ``node`` and the sample (q, qd), exactly (the steer is deterministic)."""
        side = b"f" if forward else b"b"
        return side + tree.Q[node].tobytes() + tree.QD[node].tobytes() + q.tobytes() + qd.tobytes()

    def _confirm(self, tree: Tree, i: int, forward: bool) -> int | None:
        """Check the deferred points of every edge from node i to its root, root side first
        (:mod:`impactctl.planning.lazy`). Returns None when all pass, else the iteration that made the edge
        that failed (remembered as refused, with the checks an eager check would have made)."""
        branch = []
        while tree.parent[i] >= 0:
            branch.append(i)
            i = int(tree.parent[i])
        for j in reversed(branch):
            pending = tree.pending[j]
            if pending is None:
                continue
            self._deferred -= pending.count
            tree.pending[j] = None
            failed_at = pending.first_invalid(self._scan)
            if failed_at is not None:
                key = self._edge_key(tree, int(tree.parent[j]), forward, tree.Q[j], tree.QD[j])
                self._refused[key] = failed_at
                return int(tree.born[j])
        return None

    # -------------------------------------------------------------------------------------- sampling
    def _sample(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """q uniform in the limits; qd uniform among velocities from which each joint can still stop
        inside its limits: |qd| <= min(vmax, sqrt(2 amax * distance to the limit ahead)), scaled by
        ``options.sample_velocity_scale``."""
        lim = self.limits
        q = rng.uniform(lim.q_min, lim.q_max)
        u = rng.uniform(0.0, 1.0, lim.dof)
        scale = self.options.sample_velocity_scale
        qd = [scale * (-bn + ui * (bp + bn)) for ui, bp, bn in (  # on floats: numpy's operations, value for value
            (ui, min(vm, math.sqrt(a2 * (hi - x))), min(vm, math.sqrt(a2 * (x - lo))))
            for ui, x, lo, hi, vm, a2 in zip(u.tolist(), q.tolist(), *self._sample_bounds, strict=True))]
        return q, np.array(qd)

    # --------------------------------------------------------------------------------------- extend
    def _extend(self, tree: Tree, forward: bool, q: np.ndarray, qd: np.ndarray, it: int) -> tuple[int, float] | None:
        """Connect the state (q, qd) to ``tree`` from its nearest node by go-to time.

        Cheap lower bound max_i T_i for every node in one call, exact synchronised time for the k best
        (for all nodes at once while the tree has at most k);
        up to ``parent_attempts`` of them are tried, nearest first, until an edge stays in the limits
        and is valid: its prefix of check points at once, the rest deferred (:mod:`impactctl.planning.lazy`);
        an edge known to fail its deferred points counts as checked and refused. ``it``: the iteration.

        Returns:
            (node index, cost-to-root [s]) or None.
        """
        lim, m = self.limits, tree.size
        Q, QD = tree.Q[:m], tree.QD[:m]
        k = min(self.options.k_nearest_exact, m)
        if k < m:
            lb = dimit.goto_time(Q, QD, q, qd, lim, False) if forward else \
                dimit.goto_time(q, qd, Q, QD, lim, False)
            cand = np.argpartition(lb, k - 1)[:k]
            cand = np.sort(cand[np.isfinite(lb[cand])])
            if cand.size == 0:
                return None
        else:  # a small tree: every node is a candidate, the lower bound would select nothing
            cand = np.arange(m)
        if forward:
            exact = dimit.goto_time(tree.Q[cand], tree.QD[cand], q, qd, lim, True)
        else:
            exact = dimit.goto_time(q, qd, tree.Q[cand], tree.QD[cand], lim, True)
        for j in np.lexsort((cand, exact))[: self.options.parent_attempts]:
            t_go = float(exact[j])
            if not math.isfinite(t_go):
                break
            node = int(cand[j])
            known = self._refused.get(self._edge_key(tree, node, forward, q, qd)) if self._refused else None
            if known is not None:
                self._offset += known
                continue
            q0, v0, q1, v1 = (tree.Q[node], tree.QD[node], q, qd) if forward else (q, qd, tree.Q[node], tree.QD[node])
            seg = dimit.steer_arrays(q0, v0, q1, v1, lim, duration=t_go)
            if seg is None:
                continue
            ok, pending = check_edge_prefix(seg, self._scan, self.options.edge_resolution_rad, self._v_bound)
            if ok:
                cost = float(tree.cost[node]) + t_go
                self._deferred += 0 if pending is None else pending.count
                return tree.add(q, qd, node, cost, int(tree.root[node]), seg, pending, it), cost
        return None

    # ------------------------------------------------------------------------------------------ plan
    def plan(self, start: JointState, goals: list[JointState], rng: np.random.Generator) -> PlanResult:
        """Plan a minimum-time valid trajectory from ``start`` to the cheapest of ``goals``.

        Args:
            start: Start state (q [rad], qd [rad/s], optional qdd [rad/s^2]); may be moving.
            goals: Alternative goal states (e.g. several IK solutions of one via-point).
            rng: Source of all randomness.

        Returns:
            A :class:`PlanResult`; failures (invalid start, no goal, budget exhausted) are statuses.
        """
        t_start, c_start = time.perf_counter(), time.process_time()
        opt, lim = self.options, self.limits
        if not isinstance(rng, np.random.Generator):
            raise PlanningError("rng must be a numpy.random.Generator", hint="use np.random.default_rng(seed)")
        self._check_dof("start", start)
        goals = list(goals)
        for i, g in enumerate(goals):
            self._check_dof(f"goals[{i}]", g)

        capped = False  # a wall-clock safety cap ended the search or the shortcutting (PlanResult.time_capped)

        def cap_hit() -> None:
            nonlocal capped
            capped = True

        first_time, first_cost = math.inf, math.inf  # when the first solution was found, its duration
        first_cpu = math.inf  # the CPU time [s] of the first solution
        self._refused.clear()
        checks0, first_checks = self._checks + self._deferred + self._offset, 0

        def effort() -> int:  # the validity checks checking every edge at once would have made (lazy.py)
            return self._checks + self._deferred + self._offset - checks0

        def result(status: PlanStatus, traj: Trajectory | None = None, duration: float = math.inf,
                   lower: float = math.inf, nf: int = 0, nb: int = 0, it: int = 0, gi: int | None = None,
                   jerk: float | None = None, n_sc: int = 0) -> PlanResult:
            return PlanResult(status, traj, float(duration), float(lower), time.perf_counter() - t_start,
                              nf, nb, it, opt.seed, gi, jerk, n_sc, first_time, first_cost, capped,
                              time.process_time() - c_start, first_cpu)

        if not self._in_limits(start) or not self._valid(start.q):
            return result(PlanStatus.START_INVALID)
        if not goals:
            return result(PlanStatus.NO_GOAL)
        ok = [i for i, g in enumerate(goals) if self._in_limits(g) and self._valid(g.q)]
        if not ok:
            return result(PlanStatus.GOAL_INVALID)

        gq = np.array([goals[i].q for i in ok])
        gqd = np.array([np.clip(goals[i].qd, -lim.v_max, lim.v_max) for i in ok])
        sq, sqd = start.q, np.clip(start.qd, -lim.v_max, lim.v_max)
        t_direct = np.atleast_1d(dimit.goto_time(sq, sqd, gq, gqd, lim, True))
        lower = float(t_direct.min())

        best_cost, best_traj, best_goal, best_pair = math.inf, None, None, None
        # Direct steer start -> each goal, fastest first (Fig. 3: the IK solutions are tried first).
        for j in np.lexsort((np.arange(len(ok)), t_direct)):
            if not math.isfinite(t_direct[j]):
                break
            seg = dimit.steer_arrays(sq, sqd, gq[j], gqd[j], lim, duration=float(t_direct[j]))
            if seg is not None and self.edge_valid(seg):
                best_cost, best_traj, best_goal = float(t_direct[j]), Trajectory((seg,)), ok[j]
                first_time, first_cost = time.perf_counter() - t_start, best_cost
                first_cpu = time.process_time() - c_start
                first_checks = effort()
                break

        fwd = Tree(lim.dof, min(opt.max_iterations, INITIAL_NODES) + 1)  # grown by doubling
        bwd = Tree(lim.dof, min(opt.max_iterations, INITIAL_NODES) + len(ok))
        fwd.add(sq, sqd, -1, 0.0, -1, None)
        for j, i in enumerate(ok):
            bwd.add(gq[j], gqd[j], -1, 0.0, i, None)

        it = 0
        if best_cost > lower * (1.0 + 1e-12):  # the direct steer is optimal when valid and fastest
            it_best, stall = 0, opt.stall_iterations
            forward_first = True
            rollbacks: dict[int, Rollback] = {}  # iterations that made edges with deferred checks
            while it < opt.max_iterations:
                if best_pair is not None or best_traj is not None:
                    if stall is not None and it - it_best >= stall:
                        break
                if time.perf_counter() - t_start >= opt.time_budget_s:
                    capped = True
                    break
                it += 1
                back = Rollback(it, rng.bit_generator.state, (fwd.size, bwd.size), (
                    forward_first, best_cost, best_pair, best_traj, it_best, stall, first_time, first_cost,
                    first_cpu, first_checks), effort())
                q, qd = self._sample(rng)
                if self._valid(q):
                    first, second = (fwd, bwd) if forward_first else (bwd, fwd)
                    ext = self._extend(first, first is fwd, q, qd, it)
                    if ext is not None:
                        ext2 = self._extend(second, second is fwd, q, qd, it)
                        if ext2 is not None and ext[1] + ext2[1] < best_cost:
                            ia, ib = (ext[0], ext2[0]) if first is fwd else (ext2[0], ext[0])
                            failed = self._confirm(fwd, ia, True)
                            if failed is None:
                                failed = self._confirm(bwd, ib, False)
                            if failed is not None:  # an edge refused late: redo the search from where it was made
                                rollbacks[it] = back
                                to = rollbacks[failed]
                                rng.bit_generator.state = to.rng_state
                                fwd.truncate(to.sizes[0])
                                bwd.truncate(to.sizes[1])
                                self._deferred = fwd.deferred() + bwd.deferred()
                                self._offset += to.effort - effort()
                                (forward_first, best_cost, best_pair, best_traj, it_best, stall, first_time,
                                 first_cost, first_cpu, first_checks) = to.incumbent
                                rollbacks = {k: v for k, v in rollbacks.items() if k < failed}
                                it = failed - 1
                                continue
                            best_cost, it_best = ext[1] + ext2[1], it
                            if not math.isfinite(first_time):
                                first_time, first_cost = time.perf_counter() - t_start, best_cost
                                first_cpu = time.process_time() - c_start
                                first_checks = effort()
                                stall = _stall_after_first(opt, it)
                            best_pair, best_traj = (ia, ib), None
                if fwd.pending[-1] is not None and fwd.born[fwd.size - 1] == it or \
                        bwd.pending[-1] is not None and bwd.born[bwd.size - 1] == it:
                    rollbacks[it] = back
                forward_first = not forward_first  # Algorithm 1, lines 31-32.

        if best_pair is not None:
            ia, ib = best_pair
            best_traj = Trajectory(tuple(fwd.branch(ia)[::-1] + bwd.branch(ib)))
            best_goal = int(bwd.root[ib])
        if best_traj is None:
            return result(PlanStatus.TIMEOUT, lower=lower, nf=fwd.size, nb=bwd.size, it=it)

        def goto(q0: np.ndarray, v0: np.ndarray, q1: np.ndarray, v1: np.ndarray) -> np.ndarray:
            return dimit.goto_time(q0, v0, q1, v1, lim)

        traj, n_sc = best_traj, 0
        sc_checks0 = self._checks
        sc_budget = None if opt.shortcut_effort is None else opt.shortcut_effort * first_checks

        def spent() -> bool:  # the shortcut's effort budget, relative to the first solution's
            return sc_budget is not None and self._checks - sc_checks0 >= sc_budget

        if opt.shortcut_iterations > 0 and best_cost > lower * (1.0 + 1e-9):
            traj, n_sc = shortcut(traj, lambda a, b, t: dimit.steer(a, b, lim, duration=t), self.edge_valid,
                                  rng, opt.shortcut_iterations, opt.shortcut_time_s, goto_time=goto,
                                  stall=opt.shortcut_stall, tries=opt.shortcut_tries, stop=spent,
                                  on_time_cap=cap_hit)
        duration, jerk = float(traj.duration), None
        if opt.steering == "ruckig":
            # Retime the tree path (its waypoints are slow sampled states); the shortcut path's joins
            # often lie on vmax-coasting stretches where Ruckig's DoF synchronisation needs much longer
            # durations, so it is only the fallback. Then shortcut again with the jerk-limited steer.
            assert best_goal is not None  # set together with best_traj
            goal = goals[best_goal]
            jl = None
            for path in (best_traj, traj):
                jl = retime_jerk_limited(path, start, goal, lim, self.edge_valid)
                if jl is not None:
                    break
            if jl is None:
                return result(PlanStatus.TIMEOUT, lower=lower, nf=fwd.size, nb=bwd.size, it=it, n_sc=n_sc)
            if opt.shortcut_iterations > 0:
                jl, n_jl = shortcut(jl, lambda a, b, t: jerk_steer(a, b, lim), self.edge_valid, rng,
                                    opt.shortcut_iterations, opt.shortcut_time_s, goto_time=goto,
                                    stall=opt.shortcut_stall, on_time_cap=cap_hit)
                n_sc += n_jl
            traj, jerk = jl, float(jl.duration)
        return result(PlanStatus.FOUND, traj, duration, lower, fwd.size, bwd.size, it, best_goal, jerk, n_sc)
