"""Logistics throughput: pick → toss versus pick → place, the reason impact-driven logistics exists.

One Panda sorts ``--parcels`` parcels (default 10) from a table in front of it into three open containers
(each parcel's container chosen in turn), starting and ending at home. Two task files are generated from
the same cell, parcels and containers; they differ only in the step after each pick:

* **toss**: ``toss`` to the parcel's slot in the container's opening (the default throw, ``objective:
  cycle``: released where the estimated cycle is shortest, ``impactctl.skills.toss_cycle``);
* **place**: ``place`` — the same planner carries the parcel into the container and lets go of it at rest
  1 cm above the floor, in the same slot.

Both pipelines share the pick and get the same method: every straight leg (the pick's descent and lift, the
place's descent into the container and its lift out) is passed non-stop through via-points with a position
**and** a velocity (``impactctl.skills.approach``): the contact and the release at rest are the only stops,
and the next step starts from the moving lift. After a toss's release the arm flows on into the next pick's
approach (or brakes for up to 0.1 s first, ``impactctl.sequencer.FlowOn``): that approach leg starts at the
release. The vertical approach is ``APPROACH_M`` = 3 cm for both, three
times the 1 cm via-point tolerance (the tool arrives along the face normal even 1 cm off) and more than the
5 mm planning margin; the tool is the closed fingertips' face, so nothing but the fingertips comes near the
parcel's top during it. Between parcels neither pipeline goes home. A pick or place ranks its IK branches
by the way on to the next step's first states (``impactctl.skills.lookahead``: a place's pre-place, a
pick's pre-grasp; before a toss, the way through the toss planned from each branch's lift,
``impactctl.skills.toss_ahead``); a toss, in
turn, estimates its way back with the pre-grasp states the next pick will offer and chooses the posture and
joint velocities its throw leaves free for that cycle (``impactctl.skills.release_flow``).

Layout: the containers (0.44 × 0.44 × 0.12 m, on the ground) stand left, right and behind the arm at
``--bin-distance`` from the base axis, default 0.72 m: the ring a cell leaves for its outfeed around the arm
and outside the infeed table, with every slot (0.62-0.73 m from the base) within the *placing* arm's reach
and room to spare — its reach with the tool pointing down ends near 0.79 m (0.78 m containers still place,
0.80 m ones are refused); 0.62 m puts the near slots 0.52 m from the base, where the arm folds.

Planned and simulated end to end (``impactctl.pipeline``); a recorder follows every parcel, and a parcel
*counts* when it rests inside its container at the end (CoM within the inner footprint, below the rim).
Prints, side by side: motion time, cycle time (motion time / parcels), the mean pick and toss/place step
durations, parcels per hour (parcels in their container per hour of motion), planning time (CPU), run success
and the ratio tossing / placing; for the tosses, how far the measured rests lie from the predicted farthest
rests (``impactctl.skills.toss_rest``: the parcel drops from the opening and slides on; a release whose parcel
would meet a wall or a parcel there with the energy to leave is refused unless, settled in the contact
simulation among the parcels lying there, it stays in; one whose touchdown rebounds over a wall is refused);
then where a cycle's time goes,
per leg (mean per parcel). The tosses aim at ``LANES`` (lanes across the direction the parcels arrive in, on
the arriving half), each pipeline into its own slots of the same containers; ``--toss-slots radial`` aims them
at the placing slots.

Usage::

    python benchmarks/throughput.py                  # 10 parcels, seed 0, containers 0.72 m away
    python benchmarks/throughput.py --bin-distance 0.62 --bin-distance 0.72
    python benchmarks/throughput.py --parcels 6 --seed 3 --keep /tmp/throughput   # keep the task files
    python benchmarks/throughput.py --toss-slots radial   # the tosses aim at the placing slots
    python benchmarks/throughput.py --seed 4 --per-parcel # and every parcel's legs, per mode
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from impactctl.errors import TaskFileError
from impactctl.pipeline import plan_file, run_planned
from impactctl.plan_types import Piece, SequencePlan, TimedEvent
from impactctl.robot import load_robot

PARCEL = (0.08, 0.06, 0.05)  # [m] edge lengths
TABLE = {"kind": "box", "size": [0.40, 0.80, 0.02], "pose": {"position": [0.50, 0.0, -0.01]}}  # top at z = 0
BIN_SIZE = (0.44, 0.44, 0.12)  # [m] outer size; walls 0.01 m
BIN_WALL = 0.01
#: Container directions [deg] about the base: both sides of the arm and behind it, the table in front.
BIN_ANGLES_DEG = {"bin_left": 85.0, "bin_right": -85.0, "bin_back": 140.0}
#: Offsets (tangential, radial) [m] of the parcels' slots in a container, in the order they are filled.
SLOTS = ((0.0, 0.0), (0.1, 0.0), (-0.1, 0.0), (0.0, -0.1), (0.0, 0.1))
#: ``--toss-slots lanes``: offsets (across, along) [m] in the frame of the direction a tossed parcel arrives in
#: (``ARRIVAL_TURN_DEG``): four lanes side by side on the arriving half, so that a parcel sliding on after its
#: landing (``impactctl.skills.toss_rest``) runs along its own lane, past the parcels sorted before it. The
#: placing hand does not fit the outer lanes near the walls: placing keeps ``SLOTS``.
LANES = ((0.045, -0.06), (-0.045, -0.06), (0.135, -0.06), (-0.135, -0.06))
#: The arm swings from the table towards a container about its base and throws on the way, so a parcel
#: arrives turned from the radial direction towards the swing's, by about this angle [deg] (the plans'
#: landing velocities lie within 10 deg of it).
ARRIVAL_TURN_DEG = 55.0
TOSS_TOLERANCE_M = 0.05  # [m] landing tolerance at the opening (the slot's room before the walls)
APPROACH_M = 0.03  # [m] vertical approach / lift of pick and place (see the module doc)
DEFAULT_BIN_DISTANCE_M = 0.72
#: Legs of a cycle: (skill, piece phase prefix) -> the leg it is (mean per parcel in the second table).
LEGS = {("pick", "pre-grasp"): "approach", ("pick", "attach"): "grasp", ("pick", "lift"): "lift",
        ("toss", "release"): "carry / run-up", ("place", "pre-place"): "carry / run-up",
        ("place", "place"): "release (descent)", ("toss", "brake"): "brake / lift out",
        ("place", "lift"): "brake / lift out", ("move", "move"): "home (once)"}


@dataclass(frozen=True)
class Mode:
    """One way of sorting: its name and the result of running its task file."""

    name: str
    success: bool
    motion_s: float
    planning_s: float
    wall_s: float
    in_container: int
    parcels: int
    failure: str
    pick_s: float = 0.0  # mean duration of a pick step [s]
    sort_s: float = 0.0  # mean duration of a toss / place step [s]
    legs: tuple[tuple[str, float], ...] = ()  # (leg, summed duration / parcels [s]), in LEGS order
    #: tosses: (‖measured − predicted rest‖ [m], measured rest beyond the predicted one along the landing [m])
    rests: tuple[tuple[float, float], ...] = ()
    per_parcel: tuple[tuple[float, ...], ...] = ()  # per parcel, its legs' durations [s] in LEGS order (no home)

    @property
    def cycle_s(self) -> float:
        return self.motion_s / self.parcels

    @property
    def parcels_per_hour(self) -> float:
        return 3600.0 * self.in_container / self.motion_s if self.motion_s > 0 else 0.0


class FinalPoses:
    """A recorder keeping the last pose of every object (the :class:`impactctl.sim.outcomes.Recorder` protocol)."""

    def __init__(self) -> None:
        self.positions: dict[str, np.ndarray] = {}

    def on_tick(self, t: float, arm_states: Mapping[str, tuple[np.ndarray, ...]],
                refs: Mapping[str, tuple[np.ndarray, ...]], object_poses: Mapping[str, tuple[np.ndarray, ...]]
                ) -> None:
        for name, pose in object_poses.items():
            self.positions[name] = np.asarray(pose[0], dtype=float)

    def on_event(self, t: float, event: TimedEvent) -> None:
        return None


def parcel_positions(n: int, rng: np.random.Generator) -> list[tuple[float, float]]:
    """``n`` parcel centres (x, y) [m] on the table: a 2-column grid, order shuffled by ``rng``."""
    rows = (n + 1) // 2
    ys = np.linspace(-0.30, 0.30, rows) if rows > 1 else np.array([0.0])
    cells = [(x, float(y)) for y in ys for x in (0.40, 0.58)][:n]
    order = rng.permutation(len(cells))
    return [cells[i] for i in order]


def bins(distance_m: float) -> dict[str, tuple[float, float]]:
    """Container centres (x, y) [m] at ``distance_m`` from the base axis."""
    return {name: (distance_m * float(np.cos(np.radians(a))), distance_m * float(np.sin(np.radians(a))))
            for name, a in BIN_ANGLES_DEG.items()}


def slot(centre: tuple[float, float], k: int, lanes: bool = False) -> tuple[float, float]:
    """The (x, y) [m] of the ``k``-th slot of the container at ``centre`` (``lanes``: of ``LANES``)."""
    c = np.asarray(centre)
    if lanes:
        heading = float(np.arctan2(c[1], c[0]))
        heading += float(np.sign(heading)) * np.radians(ARRIVAL_TURN_DEG)  # swinging away from the table
        along = np.array([np.cos(heading), np.sin(heading)])
        da, dl = LANES[k % len(LANES)]
        x, y = c + da * np.array([-along[1], along[0]]) + dl * along
        return float(x), float(y)
    radial = c / np.linalg.norm(c)
    tangent = np.array([-radial[1], radial[0]])
    dt, dr = SLOTS[k % len(SLOTS)]
    x, y = c + dt * tangent + dr * radial
    return float(x), float(y)


def task(mode: str, n: int, rng: np.random.Generator, distance_m: float, objective: str = "cycle",
         lanes: bool = False) -> dict:
    """The sorting task file (as a dict) for ``mode`` (``toss`` or ``place``), containers ``distance_m`` away;
    ``objective``: the tosses' release objective (``cycle`` or ``landing``); ``lanes``: the tosses aim at
    ``LANES``."""
    half_z = 0.5 * PARCEL[2]
    objects = {f"p{k}": {"size": list(PARCEL), "mass": 0.3, "pose": {"position": [x, y, half_z]}}
               for k, (x, y) in enumerate(parcel_positions(n, rng))}
    fixtures: dict = {"table": TABLE}
    for name, (x, y) in bins(distance_m).items():
        fixtures[name] = {"kind": "container", "size": list(BIN_SIZE), "wall": BIN_WALL,
                          "pose": {"position": [x, y, 0.5 * BIN_SIZE[2]]}}
    steps: list[dict] = []
    centres = bins(distance_m)
    names = list(centres)
    filled: dict[str, int] = {}
    for k, name in enumerate(objects):
        b = names[k % len(names)]
        steps.append({"skill": "pick", "robot": "panda", "object": name, "approach_height": APPROACH_M})
        # one slot per parcel, away from the parcels sorted before
        x, y = slot(centres[b], filled.get(b, 0), lanes and mode == "toss")
        filled[b] = filled.get(b, 0) + 1
        if mode == "toss":
            steps.append({"skill": "toss", "robot": "panda", "object": name,
                          "target": {"position": [x, y, BIN_SIZE[2]]}, "tolerance_m": TOSS_TOLERANCE_M,
                          "objective": objective})
        else:
            steps.append({"skill": "place", "robot": "panda", "object": name,
                          "target": {"position": [x, y, BIN_WALL + half_z]},
                          "approach_height": APPROACH_M})
    steps.append({"skill": "move", "robot": "panda", "q": home_q()})  # both modes end at home, at rest
    return {"cell": "panda", "description": f"sort {n} parcels into 3 containers by {mode}",
            "objects": objects, "fixtures": fixtures, "steps": steps,
            "sim": {"settle_time_s": 1.0}}


def home_q() -> list[float]:
    """The Panda's home configuration [rad] (where both modes start and end)."""
    return [float(v) for v in load_robot("panda").arms["panda"].home]


def inside(position: np.ndarray, centre: tuple[float, float]) -> bool:
    """The CoM [m] rests inside the container centred at ``centre``: within its inner footprint, below its rim."""
    inner = 0.5 * BIN_SIZE[0] - BIN_WALL
    return bool(abs(position[0] - centre[0]) <= inner and abs(position[1] - centre[1]) <= inner
                and position[2] <= BIN_SIZE[2])


def run(mode: str, n: int, seed: int, distance_m: float, workdir: Path, objective: str = "cycle",
        lanes: bool = False) -> Mode:
    """Generate, plan and simulate the ``mode`` task file; count the parcels resting in their container."""
    doc = task(mode, n, np.random.default_rng(seed), distance_m, objective, lanes)
    path = workdir / f"sort_{mode}_{distance_m:.2f}.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    t0 = time.perf_counter()
    c0 = time.process_time()
    try:
        planned = plan_file(path, seed=seed)
    except TaskFileError as err:  # a step the skill refuses (e.g. a slot out of the arm's reach)
        return Mode(mode, False, 0.0, 0.0, time.perf_counter() - t0, 0, n, f"refused: {err}")
    if planned.plan is None:
        failure = planned.failure
        why = "" if failure is None else f"steps[{failure.step_index}]: {failure.message}"
        return Mode(mode, False, 0.0, time.process_time() - c0, time.perf_counter() - t0, 0, n, why)
    cpu_s = time.process_time() - c0
    poses = FinalPoses()
    outcome = run_planned(planned, recorder=poses)
    centres = list(bins(distance_m).values())
    count = sum(inside(poses.positions[name], centres[k % len(centres)]) for k, name in enumerate(doc["objects"]))
    bad = [s for s in outcome.report.steps if s.status != "ok"]
    why = "" if not bad else f"steps[{bad[0].index}] {bad[0].skill}: {bad[0].message}"
    durations = {skill: float(np.mean([s.trajectory_duration_s for s in planned.report.steps if s.skill == skill]))
                 for skill in ("pick", mode)}
    return Mode(mode, outcome.success, planned.plan.duration_s, cpu_s, time.perf_counter() - t0,
                count, n, why, durations["pick"], durations[mode], legs(planned.plan, n),
                tuple(rest for s in outcome.report.steps if (rest := rest_error(s.outcome)) is not None),
                parcel_legs(planned.plan))


def rest_error(outcome: Mapping) -> tuple[float, float] | None:
    """(‖rest_position − predicted_rest_position‖, how far the measured rest lies beyond the predicted one
    along the predicted landing's horizontal direction) [m] of a toss step's outcome, or None."""
    rest, pred, v = (outcome.get(k) for k in ("rest_position", "predicted_rest_position",
                                              "predicted_landing_velocity"))
    if rest is None or pred is None or v is None:
        return None
    d = np.subtract(rest, pred)
    u = np.asarray(v[:2], float) / max(float(np.hypot(v[0], v[1])), 1e-12)
    return float(np.linalg.norm(d)), float(d[:2] @ u)


def leg_of(plan: SequencePlan, piece: Piece) -> str:
    """The leg of ``LEGS`` a piece of the plan is."""
    skill = plan.steps[piece.step_index].skill
    return next((name for (sk, phase), name in LEGS.items() if sk == skill and piece.phase.startswith(phase)),
                "home (once)")  # the toss's retreat home when it is the last step


def legs(plan: SequencePlan, n: int) -> tuple[tuple[str, float], ...]:
    """Summed duration [s] of each leg of ``LEGS`` over the plan, per parcel."""
    total = dict.fromkeys(dict.fromkeys(LEGS.values()), 0.0)
    for piece in plan.pieces["panda"]:
        total[leg_of(plan, piece)] += float(piece.trajectory.duration)
    return tuple((name, t / n) for name, t in total.items())


def parcel_legs(plan: SequencePlan) -> tuple[tuple[float, ...], ...]:
    """Per parcel (its pick and its toss or place: steps ``2k`` and ``2k + 1`` of :func:`task`), the duration [s]
    of each leg of ``LEGS`` but the way home: where one cycle's time goes (its approach starts at the release or
    the lift out before it; a flowing toss's braking leg is cut where the next approach starts)."""
    names = [name for name in dict.fromkeys(LEGS.values()) if name != "home (once)"]
    rows: dict[int, dict[str, float]] = {}
    for piece in plan.pieces["panda"]:
        leg = leg_of(plan, piece)
        if leg != "home (once)":
            row = rows.setdefault(piece.step_index // 2, dict.fromkeys(names, 0.0))
            row[leg] += float(piece.trajectory.duration)
    return tuple(tuple(row[name] for name in names) for _, row in sorted(rows.items()))


def parcel_table(modes: list[Mode]) -> str:
    """Per mode, one row per parcel: its legs' durations [s] (:func:`parcel_legs`) and their sum."""
    names = [name for name in dict.fromkeys(LEGS.values()) if name != "home (once)"]
    lines = []
    for m in modes:
        lines.append(f"{m.name + ' parcel':<14}" + "".join(f"{name:>19}" for name in names) + f"{'cycle':>8}")
        for k, row in enumerate(m.per_parcel):
            lines.append(f"{k:<14}" + "".join(f"{d:>19.3f}" for d in row) + f"{sum(row):>8.3f}")
    return "\n".join(lines)


def table(modes: list[Mode]) -> str:
    """The side-by-side table, then the tossing / placing ratio."""
    lines = [f"{'mode':<7}{'success':>8}{'in bin':>8}{'motion s':>10}{'cycle s':>9}{'pick s':>8}{'sort s':>8}"
             f"{'parcels/h':>11}{'plan CPU s':>12}{'wall s':>8}"]
    for m in modes:
        lines.append(f"{m.name:<7}{'yes' if m.success else 'no':>8}{f'{m.in_container}/{m.parcels}':>8}"
                     f"{m.motion_s:>10.2f}{m.cycle_s:>9.2f}{m.pick_s:>8.2f}{m.sort_s:>8.2f}"
                     f"{m.parcels_per_hour:>11.0f}{m.planning_s:>12.2f}{m.wall_s:>8.1f}")
    by = {m.name: m for m in modes}
    if by["place"].parcels_per_hour > 0:
        lines.append(f"tossing / placing rate: {by['toss'].parcels_per_hour / by['place'].parcels_per_hour:.2f}x")
    for m in modes:
        if m.failure:
            lines.append(f"{m.name}: {m.failure}")
        if m.rests:
            err, beyond = np.array(m.rests).T
            lines.append(f"{m.name} rest vs predicted farthest rest ({len(err)} parcels): |error| median "
                         f"{np.median(err):.3f} / max {err.max():.3f} m; beyond it along the landing direction: "
                         f"max {beyond.max():+.3f} m, median {np.median(beyond):+.3f} m")
    lines.append(f"{'leg (s per parcel)':<20}" + "".join(f"{m.name:>8}" for m in modes))
    for k, (leg, _) in enumerate(modes[0].legs):
        lines.append(f"{leg:<20}" + "".join(f"{m.legs[k][1]:>8.3f}" if m.legs else f"{'-':>8}" for m in modes))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--parcels", type=int, default=10, help="parcels to sort (>= 1)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the parcel order and of the planner")
    ap.add_argument("--bin-distance", type=float, action="append", default=None,
                    help=f"containers this far from the base axis [m] (repeatable; default {DEFAULT_BIN_DISTANCE_M})")
    ap.add_argument("--toss-objective", choices=("cycle", "landing"), default="cycle",
                    help="the tosses' release objective (default cycle; landing: the least sensitive release)")
    ap.add_argument("--toss-slots", choices=("lanes", "radial"), default="lanes",
                    help="where the tosses aim in a container: LANES (default) or the placing slots (radial)")
    ap.add_argument("--keep", type=Path, default=None, help="write the two task files into this directory")
    ap.add_argument("--per-parcel", action="store_true", help="also print every parcel's legs (where a cycle goes)")
    args = ap.parse_args(argv)
    if args.parcels < 1:
        ap.error("--parcels must be >= 1")
    workdir = args.keep or Path(tempfile.mkdtemp(prefix="throughput_"))
    workdir.mkdir(parents=True, exist_ok=True)
    for distance in args.bin_distance or [DEFAULT_BIN_DISTANCE_M]:
        if not 0.3 <= distance <= 1.2:
            ap.error("--bin-distance must be in [0.3, 1.2] m")
        modes = [run(mode, args.parcels, args.seed, distance, workdir, args.toss_objective,
                     args.toss_slots == "lanes") for mode in ("toss", "place")]
        print(f"containers {distance:.2f} m from the base, {args.parcels} parcels, seed {args.seed}, "
              f"toss objective {args.toss_objective}, toss slots {args.toss_slots}, load {os.getloadavg()[0]:.1f}")
        print(table(modes))
        if args.per_parcel:
            print(parcel_table(modes))
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
