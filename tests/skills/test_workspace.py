"""Tossing workspace (Algorithm 3) and the `impactctl workspace` command function."""

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from impactctl.errors import ImpactError
from impactctl.robot import load_robot
from impactctl.skills.ballistics import landing
from impactctl.skills.workspace import TossWorkspace, layer_heights, reachable_workspace, tossing_workspace


@pytest.fixture(scope="module")
def arm():
    return load_robot("panda").arms["panda"]


@pytest.fixture(scope="module")
def ws(arm):
    return tossing_workspace([arm], np.random.default_rng(0), -0.3, 0.3, 0.1, samples=400, velocities_per_sample=8)


def test_launch_velocities_respect_the_task_bounds(arm):
    reach = reachable_workspace([arm], np.random.default_rng(1), samples=100, velocities_per_sample=5)
    assert reach.positions.shape == (100, 3) and reach.velocities.shape == (100, 5, 3)
    assert np.linalg.norm(reach.velocities, axis=2).max() <= arm.ee_v_max + 1e-12


def test_layers_and_coverage(ws):
    np.testing.assert_allclose(ws.z_layers, [-0.3, -0.2, -0.1, 0.0, 0.1, 0.2, 0.3], atol=1e-12)
    cov = ws.coverage()
    assert all(c.area_m2 > 0.5 and 0 <= c.r_min < c.r_max < 1.6 for c in cov)
    assert cov[0].area_m2 > cov[-1].area_m2  # lower layers are reached farther


def test_contains_and_closest(ws, arm):
    # A landing computed from one of the samples' own kind of launch: a slow drop in front of the arm.
    p0 = arm.fk(arm.home).translation
    land = landing(p0, [0.3, 0.0, 0.0], 0.0)
    assert ws.contains(land.position)
    far = np.array([3.0, 0.0, 0.0])
    assert not ws.contains(far)
    c = ws.closest(far)
    assert ws.contains(c) and c[0] > 0.8 and c[2] in ws.z_layers
    assert not ws.contains([0.5, 0.0, 2.0])  # no such layer


def test_save_and_load(ws, tmp_path):
    path = tmp_path / "ws.npz"
    ws.save_npz(path)
    back = TossWorkspace.load_npz(path)
    np.testing.assert_array_equal(back.occupancy, ws.occupancy)
    assert back.coverage() == ws.coverage()
    with pytest.raises(ImpactError):
        TossWorkspace.load_npz(tmp_path / "missing.npz")


def test_layer_heights_reject_bad_input():
    for args in ((0.5, -0.7, 0.1), (-0.7, 0.5, 0.0), (-0.7, float("nan"), 0.1)):
        with pytest.raises(ImpactError):
            layer_heights(*args)


def _runner():
    from impactctl.cli.workspace import workspace

    app = typer.Typer()
    app.command("workspace")(workspace)
    app.callback()(lambda: None)
    return app


@pytest.mark.parametrize("args", [["--z-min", "1", "--z-max", "0"], ["--step", "0"], ["--samples", "0"],
                                  ["--z-min", "nan"], ["--target", "1,2"]])
def test_cli_rejects_bad_numbers(args):
    from impactctl.cli.common import CommandFailed

    res = CliRunner().invoke(_runner(), ["workspace", "--toss", *args])
    assert isinstance(res.exception, CommandFailed) and res.exception.exit_code == 2


def test_cli_answers_is_this_target_tossable(tmp_path):
    from impactctl.cli.common import CommandFailed

    base = ["workspace", "--toss", "--z-min", "-0.1", "--z-max", "0.1", "--samples", "300", "--velocities", "8"]
    res = CliRunner().invoke(_runner(), base + ["--target", "0.6,0.0,0.0", "--out", str(tmp_path / "w.npz"),
                                                "--plot", str(tmp_path / "w.png")])
    assert res.exit_code == 0, res.output
    assert "is tossable" in res.output and (tmp_path / "w.png").stat().st_size > 1000
    res = CliRunner().invoke(_runner(), base + ["--target", "3,0,0"])
    assert isinstance(res.exception, CommandFailed) and res.exception.exit_code == 2
    assert "closest reachable" in res.exception.message
