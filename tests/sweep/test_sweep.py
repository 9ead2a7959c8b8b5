"""Monte Carlo sweeps: statistics, perturbations, executors that agree, bad input."""

from __future__ import annotations

import json
import math
import socket
from pathlib import Path

import numpy as np
import pytest

from impactctl.cli.app import main
from impactctl.pipeline import plan_file
from impactctl.skills.payloads import release_delay_s
from impactctl.sweep import (
    Perturbation,
    SampleDraw,
    landing_stats,
    perturbed_plan,
    perturbed_task,
    run_samples,
    sample_generator,
    wilson_interval,
)
from impactctl.sweep.engine import summarise
from impactctl.sweep.perturbation import PerturbationError
from impactctl.sweep.sample import SweepJob
from impactctl.sweep.statistics import CHI2_2DOF_95

MINI_TOSS = """\
cell: panda
objects:
  cube: {size: [0.05, 0.05, 0.05], mass: 0.2, held_by: panda}
fixtures:
  bin: {kind: container, size: [0.30, 0.30, 0.15], pose: {position: [0.75, 0.0, 0.075]}}
steps:
  - skill: toss
    robot: panda
    object: cube
    target: {position: [0.75, 0.0, 0.15]}
    landing_velocity: [1.0, 0.0, -2.5]
planner: {seed: 1}
sim: {settle_time_s: 0.2}
"""


@pytest.fixture(scope="module")
def mini_task(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("sweep") / "mini_toss.yaml"
    path.write_text(MINI_TOSS)
    return path


@pytest.fixture(scope="module")
def planned(mini_task: Path):
    return plan_file(mini_task)


def test_wilson_interval_matches_the_closed_form_values() -> None:
    # Wilson (1927) for 8 of 10 at 95 %: [0.4902, 0.9433] (e.g. Agresti & Coull 1998, table 1 method).
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-4)
    assert hi == pytest.approx(0.9433, abs=1e-4)
    assert wilson_interval(0, 5)[0] == 0.0 and wilson_interval(5, 5)[1] == 1.0
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_landing_ellipse_holds_95_percent_of_a_normal_cloud() -> None:
    rng = np.random.default_rng(3)
    cov = np.array([[0.02 ** 2, 0.6 * 0.02 * 0.01], [0.6 * 0.02 * 0.01, 0.01 ** 2]])
    xy = rng.multivariate_normal([0.01, -0.02], cov, size=4000)
    points = np.column_stack([xy + [1.0, 0.5], np.full(len(xy), 0.2)])
    stats = landing_stats(points, (1.0, 0.5, 0.2))
    assert stats.count == 4000
    assert stats.offset_mean_m[0] == pytest.approx(0.01, abs=1e-3)
    assert stats.offset_mean_m[1] == pytest.approx(-0.02, abs=1e-3)
    assert stats.std_m[0] == pytest.approx(0.02, rel=0.05)
    assert stats.std_m[1] == pytest.approx(0.01, rel=0.05)
    a, b = stats.ellipse_axes_m
    phi = stats.ellipse_angle_rad
    rot = np.array([[math.cos(phi), math.sin(phi)], [-math.sin(phi), math.cos(phi)]])
    local = (xy - np.asarray(stats.offset_mean_m[:2])) @ rot.T
    inside = ((local[:, 0] / a) ** 2 + (local[:, 1] / b) ** 2 <= 1.0).mean()
    assert inside == pytest.approx(0.95, abs=0.01)
    radii = np.linalg.norm(points[:, :2] - [1.0, 0.5], axis=1)
    assert (radii <= stats.p95_radius_m).mean() == pytest.approx(0.95, abs=0.005)
    assert CHI2_2DOF_95 == pytest.approx(5.991, abs=1e-3)


def test_perturbation_rejects_negative_and_non_finite_sigmas() -> None:
    with pytest.raises(PerturbationError, match="release-jitter-s"):
        Perturbation(release_jitter_s=-0.01)
    with pytest.raises(PerturbationError, match="mass-rel"):
        Perturbation(mass_rel=float("nan"))


def test_sample_generators_are_independent_of_order() -> None:
    a = sample_generator(5, 3).standard_normal(4)
    sample_generator(5, 2).standard_normal(4)
    assert np.array_equal(a, sample_generator(5, 3).standard_normal(4))
    assert not np.array_equal(a, sample_generator(5, 4).standard_normal(4))
    assert np.array_equal(np.random.SeedSequence(5).spawn(4)[3].generate_state(4),
                          np.random.SeedSequence(5, spawn_key=(3,)).generate_state(4))


def test_perturbed_world_changes_the_objects_only(planned) -> None:
    task = planned.task
    draw = SampleDraw(0, (0.0,), {"cube": 1.5}, {"cube": 0.5}, {"cube": 20.0})
    changed = perturbed_task(task, draw)
    assert changed.objects["cube"].mass == pytest.approx(1.5 * task.objects["cube"].mass)
    assert changed.objects["cube"].principal_inertia() == pytest.approx(
        tuple(1.5 * v for v in task.objects["cube"].principal_inertia()))
    assert changed.objects["cube"].friction == pytest.approx(0.5 * task.objects["cube"].friction)
    assert changed.objects["cube"].restitution == 1.0  # clipped to [0, 1]
    assert changed.steps == task.steps and changed.fixtures == task.fixtures
    assert task.objects["cube"].mass == 0.2  # the nominal task is untouched


@pytest.mark.parametrize("offset", [0.012, -0.012])
def test_release_offsets_move_the_release_instant(planned, offset: float) -> None:
    plan = planned.plan
    release = next(e for e in plan.events if e.kind == "release")
    planned_at = release.time_s + release_delay_s(release.data)
    shifted = perturbed_plan(plan, SampleDraw(0, (offset,), {}, {}, {}))
    moved = next(e for e in shifted.events if e.kind == "release")
    assert moved.time_s + moved.data.release_delay_s == pytest.approx(planned_at + offset, abs=1e-12)
    assert moved.data.release_delay_s >= 0.0
    assert shifted.pieces is plan.pieces  # the arm moves as planned


def test_pool_ray_and_in_process_sweeps_agree(planned) -> None:
    pytest.importorskip("ray")
    task, plan, seed = planned.task, planned.plan, planned.seed
    job = SweepJob(task, plan, Perturbation(release_jitter_s=0.01, mass_rel=0.1, friction_rel=0.1), seed)
    one = run_samples(job, range(3), executor="local", workers=1)
    pool = run_samples(job, range(3), executor="local", workers=2)
    ray = run_samples(job, range(3), executor="ray", workers=2)
    assert one == pool == ray
    landings = [s.steps[0].landing_position for s in one]
    assert all(p is not None for p in landings)
    assert len({p for p in landings}) == 3  # the jitter moved every landing
    summary = summarise(plan, one)[0]
    assert summary.landing is not None and summary.landing.count == 3
    assert 0.0 <= summary.success_ci95[0] <= summary.success_probability <= summary.success_ci95[1] <= 1.0


def test_cli_sweep_writes_json_and_plot(mini_task: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    pytest.importorskip("matplotlib")
    out, png = tmp_path / "sweep.json", tmp_path / "sweep.png"
    rc = main(["sweep", str(mini_task), "--samples", "2", "--release-jitter-s", "0.005", "--out", str(out),
               "--plot", str(png), "--json"])
    assert rc == 0
    printed = json.loads(capsys.readouterr().out)
    written = json.loads(out.read_text())
    assert printed["steps"] == written["steps"]
    assert written["samples"] == 2 and written["seed"] == 1
    step = written["steps"][0]
    assert step["skill"] == "toss" and len(step["landing_std_m"]) == 3
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("args, expected", [
    (["--samples", "0"], "--samples"),
    (["--samples", "2", "--release-jitter-s", "-0.1"], "--release-jitter-s"),
    (["--samples", "2", "--address", "127.0.0.1:6379"], "--address applies to --executor ray only"),
    (["--samples", "2", "--executor", "dask"], "unknown executor"),
])
def test_cli_sweep_bad_input_exits_2(mini_task: Path, capsys: pytest.CaptureFixture, args: list[str],
                                     expected: str) -> None:
    assert main(["sweep", str(mini_task), *args]) == 2
    assert expected in capsys.readouterr().err


def test_cli_sweep_unreachable_ray_address_exits_2(mini_task: Path, capsys: pytest.CaptureFixture) -> None:
    pytest.importorskip("ray")
    rc = main(["sweep", str(mini_task), "--samples", "1", "--executor", "ray", "--address",
               f"127.0.0.1:{_free_port()}"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "cannot reach the Ray cluster" in err and "ray start --head" in err


def test_cli_sweep_without_ray_installed_exits_2(mini_task: Path, capsys: pytest.CaptureFixture,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    import builtins

    real_import = builtins.__import__

    def no_ray(name: str, *args, **kwargs):
        if name == "ray" or name.startswith("ray."):
            raise ImportError("No module named 'ray'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    assert main(["sweep", str(mini_task), "--samples", "1", "--executor", "ray"]) == 2
    assert "impactctl[ray]" in capsys.readouterr().err


def test_a_task_that_does_not_plan_cannot_be_swept(mini_task: Path, capsys: pytest.CaptureFixture,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    # every planner query times out: the sweep stops before any sample (exit 1) and names the step
    import impactctl.sequencer as sequencer
    from impactctl.planning import BiRRT, PlanResult, PlanStatus

    class TimingOut(BiRRT):
        def plan(self, start, goals, rng) -> PlanResult:  # noqa: ANN001 — BiRRT.plan's signature
            return PlanResult(PlanStatus.TIMEOUT, None, math.inf, math.inf, 0.0, 1, 1, 0, None, None)

    monkeypatch.setattr(sequencer, "BiRRT", TimingOut)
    rc = main(["sweep", str(mini_task), "--samples", "2"])
    err = capsys.readouterr().err
    assert rc == 1, err
    assert "steps[0] (toss)" in err and "nothing to sweep" in err
