"""Runs the peer planner DIMT-RRT on the planning benchmark's scenes (used by ``benchmarks/planning.py --peer``).

The peer is a Python reproduction of Kunz & Stilman, "Probabilistically complete kinodynamic planning for
robot manipulators with acceleration limits" (IROS 2014): a bidirectional RRT whose steering is the same
double-integrator minimum-time problem as ours, connecting a sample to the nearest node of each tree (by
minimum time, a linear scan) and stopping at the first connection. It is not part of this repository:
check it out anywhere and pass that folder, e.g.

    git clone https://github.com/cc299792458/dimt-rrt /tmp/dimt-rrt
    .venv/bin/python benchmarks/planning.py --seeds 10 --peer /tmp/dimt-rrt

The peer's algorithm is not changed. It was written for NumPy < 2, which silently turned one-element arrays
into scalars (its ``np.zeros([1])`` zeros and one-element positions assigned into an array); NumPy 2 raises
instead, so :func:`_numpy2_shim` converts one-element arrays to floats where its helper functions return
them -- the conversion old NumPy made. It gets the same start, goal (with its velocity), joint limits and the same
inflated validity check as our planner; its randomness is numpy's global generator, seeded per query. It has
no time budget of its own, so the validity check this adapter gives it raises once the budget has passed
(the query then counts as not solved, at the time it used). Its path is the list of tree states it returns;
its duration is the sum of the peer's own minimum times between consecutive states (how the peer itself
draws its path), and that path is verified at 1 kHz against the exact obstacles with the peer's own
trajectory evaluation.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import time
import types
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from impactctl.types import JointLimits

#: Validity samples per second of trajectory when the peer's path is verified [1/s].
VERIFY_RATE_HZ = 1000.0


@dataclass(frozen=True)
class PeerRun:
    """One peer query: solved or not, wall-clock time [s], path duration [s] (nan unless solved), whether the
    path is valid at 1 kHz against the exact obstacles, the peer's exception (``""`` when none) and the CPU
    time of the query [s] (``time.process_time``; the path's verification not included)."""

    found: bool
    time_s: float
    duration_s: float
    valid_1khz: bool
    error: str = ""
    cpu_s: float = float("nan")


def _scalar(x: Any) -> Any:
    """A one-element array as a float (what NumPy < 2 did implicitly); anything else unchanged."""
    return float(x.reshape(-1)[0]) if isinstance(x, np.ndarray) and x.size == 1 else x


def _numpy2_shim(modules: dict[str, types.ModuleType]) -> None:
    """Wrap the peer's helpers that return one-element arrays so that they return floats (see the module
    docstring); the wrapped functions are looked up by name in the modules that call them."""
    quad = modules["solve_quadratic"].solve_quadratic
    fixed = modules["fixed_time_trajectory"].fixed_time_trajectory
    state = modules["get_motion_state"].get_motion_state_at_local_t

    def solve_quadratic(*args: Any, **kwargs: Any) -> Any:
        return tuple(_scalar(x) for x in quad(*args, **kwargs))

    def fixed_time_trajectory(*args: Any, **kwargs: Any) -> Any:
        info = fixed(*args, **kwargs)
        return None if info is None else {k: _scalar(v) for k, v in info.items()}

    def get_motion_state_at_local_t(*args: Any, **kwargs: Any) -> Any:
        return tuple(_scalar(x) for x in state(*args, **kwargs))

    for name in ("one_dof_minimum_time", "fixed_time_trajectory", "infeasible_time_interval"):
        modules[name].solve_quadratic = solve_quadratic  # type: ignore[attr-defined]
    modules["double_integrator_minimum_time"].fixed_time_trajectory = fixed_time_trajectory  # type: ignore[attr-defined]
    modules["get_motion_state"].get_motion_state_at_local_t = get_motion_state_at_local_t  # type: ignore[attr-defined]


class _BudgetSpent(Exception):
    """Raised inside the peer's validity check once the time budget has passed."""


class Peer:
    """The peer's modules, imported from a checkout folder.

    Args:
        path: Folder holding the peer's ``dimt_rrt.py`` (a checkout of ``cc299792458/dimt-rrt``).

    Raises:
        FileNotFoundError: when ``path`` holds no ``dimt_rrt.py`` (the message says how to get it).
    """

    def __init__(self, path: str | Path) -> None:
        folder = Path(path).expanduser().resolve()
        if not (folder / "dimt_rrt.py").is_file():
            raise FileNotFoundError(f"--peer {path}: no dimt_rrt.py in {folder}; check out "
                                    "https://github.com/cc299792458/dimt-rrt there")
        if "tqdm" not in sys.modules and importlib.util.find_spec("tqdm") is None:
            # The peer imports tqdm for a progress bar of its own self-test only; it is not needed here.
            stub = types.ModuleType("tqdm")
            stub.tqdm = lambda iterable, *a, **k: iterable  # type: ignore[attr-defined]
            sys.modules["tqdm"] = stub
        sys.path.insert(0, str(folder))
        names = ("dimt_rrt", "double_integrator_minimum_time", "get_motion_state", "solve_quadratic",
                 "one_dof_minimum_time", "fixed_time_trajectory", "infeasible_time_interval")
        try:
            modules = {name: importlib.import_module(name) for name in names}
        finally:
            sys.path.remove(str(folder))
        if int(np.__version__.split(".")[0]) >= 2:
            _numpy2_shim(modules)
        self._rrt, self._dimt = modules["dimt_rrt"], modules["double_integrator_minimum_time"]
        self._motion = modules["get_motion_state"]
        self.folder = folder

    def plan(self, limits: JointLimits, is_valid: Callable[[np.ndarray], bool],
             true_valid: Callable[[np.ndarray], bool], start_q: np.ndarray, goal_q: np.ndarray,
             goal_qd: np.ndarray, seed: int, budget_s: float, max_iterations: int) -> PeerRun:
        """One query start (at rest) -> goal (moving); ``is_valid`` is what the peer plans with,
        ``true_valid`` what its path is verified against."""
        n = limits.dof
        start = np.vstack([np.asarray(start_q, float), np.zeros(n)])
        goal = np.vstack([np.asarray(goal_q, float), np.asarray(goal_qd, float)])
        bounds = np.vstack([limits.q_min, limits.q_max])
        deadline = [np.inf]

        def checker(state: np.ndarray) -> bool:  # the peer passes (2, n): positions, velocities
            if time.perf_counter() > deadline[0]:
                raise _BudgetSpent
            return bool(is_valid(state[0]))

        np.random.seed(seed)
        planner = self._rrt.DIMTRRT(start, goal, bounds, vmax=np.asarray(limits.v_max, float),
                                    amax=np.asarray(limits.a_max, float), collision_checker=checker)
        t0, c0 = time.perf_counter(), time.process_time()
        deadline[0] = t0 + budget_s
        try:
            path = planner.plan(max_iteration=max_iterations)
        except _BudgetSpent:
            return PeerRun(False, time.perf_counter() - t0, float("nan"), False, cpu_s=time.process_time() - c0)
        except Exception as exc:  # the peer's own failure (e.g. a corner case it does not handle)
            return PeerRun(False, time.perf_counter() - t0, float("nan"), False, f"{type(exc).__name__}: {exc}",
                           time.process_time() - c0)
        elapsed, cpu = time.perf_counter() - t0, time.process_time() - c0
        if path is None:
            return PeerRun(False, elapsed, float("nan"), False, cpu_s=cpu)
        duration, valid = self._verify(path, limits, true_valid)
        return PeerRun(True, elapsed, duration, valid, cpu_s=cpu)

    def _verify(self, path: list[Any], limits: JointLimits,
                true_valid: Callable[[np.ndarray], bool]) -> tuple[float, bool]:
        """(duration [s], valid at 1 kHz) of the peer's path, each piece re-steered by the peer."""
        vmax, amax, n = np.asarray(limits.v_max, float), np.asarray(limits.a_max, float), limits.dof
        total, valid = 0.0, True
        for a, b in zip(path[:-1], path[1:], strict=True):
            t = float(self._dimt.compute_traj_time(a, b, vmax, amax, n))
            total += t
            try:
                infos = self._dimt.compute_traj_infos(a, b, t, vmax, amax, n)
            except (NotImplementedError, AssertionError):  # the peer finds no profile for this piece
                valid = False
                continue
            for s in np.linspace(0.0, t, int(np.ceil(t * VERIFY_RATE_HZ)) + 1):
                q, _ = self._motion.get_motion_states_at_local_t(infos, s, n)
                if not true_valid(q):
                    valid = False
                    break
        return total, valid
