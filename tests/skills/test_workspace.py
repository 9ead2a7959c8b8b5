"""Tossing workspace (Algorithm 3) and `impactctl workspace` through the real CLI (impactctl.cli.app.main)."""

import numpy as np
import pytest

from impactctl.cli.app import main
from impactctl.errors import ImpactError
from impactctl.robot import load_robot
from impactctl.skills.ballistics import landing
from impactctl.skills.cooperative_workspace import cooperative_launches, cooperative_workspace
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


@pytest.fixture(scope="module")
def dual():
    cell = load_robot("dual_panda")
    return [cell.arms["left"], cell.arms["right"]]


def test_cooperative_workspace_covers_the_front_of_the_cell_off_the_symmetry_plane(dual):
    """Both arms holding one parcel: the landings of grasp-consistent launches at z = -0.1 m."""
    ws = cooperative_workspace(dual, np.random.default_rng(0), -0.1, 0.0, 0.1, samples=300, velocities_per_sample=8)
    cov = ws.coverage()[0]
    assert cov.z == pytest.approx(-0.1)
    # measured (seed 0, 300 x 8): 0.5825 m^2, 0.3375 m^2 of it in cells >= 0.15 m off the symmetry plane y = 0
    assert cov.area_m2 == pytest.approx(0.5825, rel=0.05)
    k, i, j = np.nonzero(ws.occupancy[:1])
    y = ws.origin[1] + (j + 0.5) * ws.resolution
    off = float(np.count_nonzero(np.abs(y) - 0.5 * ws.resolution >= 0.15)) * ws.resolution**2
    assert off == pytest.approx(0.3375, rel=0.1)
    assert ws.contains([0.62, -0.2, -0.1]) and ws.contains([0.64, 0.2, -0.1])  # off the plane, ahead
    assert not ws.contains([0.95, 0.0, -0.1])  # beyond what two arms holding a parcel throw
    # far smaller than the union of the two arms' single-arm workspaces (what --arms is not)
    union = tossing_workspace(dual, np.random.default_rng(0), -0.1, 0.0, 0.1, samples=300, velocities_per_sample=8)
    assert union.coverage()[0].area_m2 > 3 * cov.area_m2


def test_cooperative_launches_keep_the_two_arm_release_bounds(dual):
    """Every launch rises (as the two-arm release) and is no faster than the tool speed limit."""
    p, v = cooperative_launches(dual, np.random.default_rng(2), samples=60, velocities_per_sample=4)
    assert p.shape == v.shape and p.shape[0] > 0
    assert np.all(v[:, 2] >= 0.0) and np.linalg.norm(v, axis=1).max() <= min(a.ee_v_max for a in dual) + 1e-12
    with pytest.raises(ImpactError):
        cooperative_launches(dual[:1], np.random.default_rng(0))


def test_cli_cooperative_workspace(capsys):
    import json

    base = ["workspace", "--toss", "--robot", "dual_panda", "--z-min", "-0.1", "--z-max", "0.0",
            "--samples", "120", "--velocities", "4"]
    assert main(base + ["--arms", "left,right", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["cooperative"] is True and res["arms"] == ["left", "right"]
    assert [round(layer["z"], 6) for layer in res["layers"]] == [-0.1, 0.0] and res["layers"][0]["area_m2"] > 0.3
    for bad in ("left", "left,left", "left,middle"):
        assert main(base + ["--arms", bad]) == 2
        assert "--arms" in capsys.readouterr().err
    assert main(["workspace", "--arms", "left,right"]) == 2  # needs --toss
