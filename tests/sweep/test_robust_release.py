"""The robust release (toss robustness) and the sweep's check of its predicted landing dispersion."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from impactctl.cli.app import main
from impactctl.pipeline import plan_file
from impactctl.skills.release_motion import predicted_std_m
from impactctl.sweep import Perturbation, run_sweep

TOSS = """\
cell: panda
objects:
  cube: {{size: [0.05, 0.05, 0.05], mass: 0.2, held_by: panda}}
fixtures:
  bin: {{kind: container, size: [0.30, 0.30, 0.15], pose: {{position: [0.75, 0.0, 0.075]}}}}
steps:
  - skill: toss
    robot: panda
    object: cube
    target: {{position: [0.75, 0.0, 0.15]}}
    landing_velocity: [1.0, 0.0, -2.5]
{robustness}planner: {{seed: 1}}
sim: {{settle_time_s: 0.2}}
"""
SIGMA = 0.01  # [s]


def _write(directory: Path, name: str, robustness: str = "") -> Path:
    path = directory / name
    path.write_text(TOSS.format(robustness=robustness))
    return path


@pytest.fixture(scope="module")
def tasks(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("robust")
    return (_write(d, "nominal.yaml"),
            _write(d, "robust.yaml", f"    robustness: {{release_jitter_s: {SIGMA}}}\n"))


def _horizontal(prediction: dict, key: str) -> float:
    return float(np.linalg.norm(np.asarray(prediction[key], dtype=float)[:2]))


def test_robust_plan_predicts_less_dispersion_than_the_nominal(tasks: tuple[Path, Path]) -> None:
    nominal_step, robust_step = (plan_file(p).plan.steps[0] for p in tasks)
    nominal, robust = nominal_step.prediction, robust_step.prediction
    assert "predicted_landing_std_m" not in nominal  # no release jitter asked: the sensitivity only
    assert robust["release_jitter_s"] == SIGMA
    np.testing.assert_allclose(robust["predicted_landing_std_m"], predicted_std_m(robust_step.data, SIGMA))
    std_nominal = float(np.linalg.norm(predicted_std_m(nominal_step.data, SIGMA)[:2]))
    # measured: 3.0 vs 14.9 mm (1.3 vs 15.4 mm before the toss, tracker, box and sim work was merged; the
    # integrated code ends in a less robust optimum, cause not isolated yet)
    assert _horizontal(robust, "predicted_landing_std_m") <= 0.3 * std_nominal
    per_s_nominal = _horizontal(nominal, "landing_dispersion_m_per_s")
    per_s_robust = _horizontal(robust, "landing_dispersion_m_per_s")
    assert per_s_robust <= 0.5 * per_s_nominal  # measured: 0.10 vs 1.54 m/s
    assert robust["predicted_landing_error_m"] <= 1e-3  # the landing constraint still holds


def test_sweep_measures_the_predicted_dispersion_of_the_nominal_release(tasks: tuple[Path, Path]) -> None:
    result = run_sweep(tasks[0], samples=12, perturbation=Perturbation(release_jitter_s=SIGMA))
    step = result.to_dict()["steps"][0]
    check = step["landing_std_check"]
    per_s = plan_file(tasks[0]).plan.steps[0].prediction["landing_dispersion_m_per_s"]
    assert step["predicted_landing_std_m"] == pytest.approx([SIGMA * v for v in per_s], rel=0.1, abs=1e-4)
    assert check["pass"] is True and abs(check["ratio"] - 1.0) <= 0.3
    assert check["measured_horizontal_std_m"] == pytest.approx(float(np.linalg.norm(step["landing_std_m"][:2])))


@pytest.mark.slow
def test_sweep_measures_the_predicted_dispersion_of_the_robust_release(tasks: tuple[Path, Path]) -> None:
    result = run_sweep(tasks[1], samples=40, perturbation=Perturbation(release_jitter_s=SIGMA), workers=2)
    check = result.to_dict()["steps"][0]["landing_std_check"]
    assert check["pass"] is True
    nominal = run_sweep(tasks[0], samples=40, perturbation=Perturbation(release_jitter_s=SIGMA), workers=2)
    assert check["measured_horizontal_std_m"] < 0.5 * nominal.to_dict()["steps"][0]["landing_std_check"][
        "measured_horizontal_std_m"]


@pytest.mark.parametrize("value, expected", [
    ("-0.01", "greater than or equal to 0"),
    (".nan", "finite number"),
    (".inf", "finite number"),
])
def test_bad_release_jitter_is_a_located_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture, value: str,
                                                expected: str) -> None:
    path = _write(tmp_path, "bad.yaml", f"    robustness: {{release_jitter_s: {value}}}\n")
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"{path}:12:36: steps[0].robustness.release_jitter_s") and expected in err


def test_robustness_asks_for_the_jitter(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = _write(tmp_path, "empty.yaml", "    robustness: {}\n")
    assert main(["validate", str(path)]) == 2
    assert "release_jitter_s" in capsys.readouterr().err


def test_robustness_is_refused_for_a_two_arm_toss() -> None:
    from impactctl.errors import InfeasibleSkill
    from impactctl.robot import load_robot
    from impactctl.skills.toss_release import ReleaseSolution, ReleaseSolver
    from impactctl.skills.toss_robust import robust_release

    cell = load_robot("dual_panda")
    solver = ReleaseSolver(cell.arms.values())
    with pytest.raises(InfeasibleSkill, match="one-arm tosses only") as err:
        robust_release(solver, None, None, ReleaseSolution((), None), np.eye(4), np.ones(3), None,  # type: ignore[arg-type]
                       None)
    assert err.value.field == "robustness"
