"""Tossing workspace (Algorithm 3) and `impactctl workspace` through the real CLI (impactctl.cli.app.main)."""

import numpy as np
import pytest

from impactctl.cli.app import main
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
    # measured (seed 0, 400 x 8 launches; launch speeds within the release's braking room): a Monte Carlo
    # estimate, deterministic under its seed; asserted
    # within 3 % (areas) and 2 % (ranges): a 20 % lower tool speed limit moves r_max by 3.3 %
    areas, r_max = [c.area_m2 for c in cov], [c.r_max for c in cov]
    np.testing.assert_allclose(areas, [2.63, 2.56, 2.54, 2.425, 2.325, 2.2425, 2.075], rtol=0.03)
    np.testing.assert_allclose(r_max, [1.142, 1.119, 1.096, 1.072, 1.048, 1.022, 0.996], rtol=0.02)
    assert all(0 <= c.r_min < 0.03 for c in cov)  # measured <= 0.011 m: a drop right next to the base
    # every higher layer is reached less far and covers less: the same launches fall a shorter height
    assert areas == sorted(areas, reverse=True) and r_max == sorted(r_max, reverse=True)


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


@pytest.mark.parametrize("args", [["--z-min", "1", "--z-max", "0"], ["--step", "0"], ["--samples", "0"],
                                  ["--z-min", "nan"], ["--target", "1,2"]])
def test_cli_rejects_bad_numbers(args, capsys):
    assert main(["workspace", "--toss", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "internal error" not in err


def test_cli_answers_is_this_target_tossable(tmp_path, capsys):
    base = ["workspace", "--toss", "--z-min", "-0.1", "--z-max", "0.1", "--samples", "300", "--velocities", "8"]
    assert main(base + ["--target", "0.6,0.0,0.0", "--out", str(tmp_path / "w.npz"),
                        "--plot", str(tmp_path / "w.png")]) == 0
    assert "is tossable" in capsys.readouterr().out and (tmp_path / "w.png").stat().st_size > 1000
    assert TossWorkspace.load_npz(tmp_path / "w.npz").contains([0.6, 0.0, 0.0])
    assert main(base + ["--target", "3,0,0"]) == 2
    assert "closest reachable" in capsys.readouterr().err
