"""`impactctl plot`: PNGs from the log alone; without matplotlib a clear exit 2 before any work."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from impactctl.cli.app import main
from impactctl.recording.reading import Track, landing_point, read_log

ROOT = Path(__file__).parents[2]
sys.path.insert(0, str(ROOT / "tests" / "recording"))
import fakes  # noqa: E402

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def log_path(tmp_path_factory):
    from impactctl.recording import McapRecorder
    from impactctl.robot import load_robot

    tmp = tmp_path_factory.mktemp("plotlog")
    task, plan = fakes.make_task(tmp), fakes.make_plan(("left", "right"))
    path = tmp / "run.mcap"
    with McapRecorder(path, load_robot("dual_panda"), task, plan, seed=7) as rec:
        fakes.drive(rec, plan, 600)
    return path


def test_log_reads_back_into_arrays(log_path):
    log = read_log(log_path)
    assert set(log.arms) == {"left", "right"}
    left = log.arms["left"]
    assert left.measured.q.shape == left.reference.q.shape == (150, 7)  # 0.6 s at 250 Hz
    assert np.allclose(left.measured.q - left.reference.q, 1e-3)  # fakes.drive: measured = planned + 1e-3
    assert left.limits["v_max"] == [2.175] * 4 + [2.61] * 3 and left.limits["ee_v_max"] == 1.7
    assert left.tool.speed.shape == (150,) and left.measured.tau.shape == (150, 7)
    assert log.objects["parcel"].position.shape == (60, 3)  # /tf at 100 Hz
    assert [e.kind for e in log.events] == ["attach", "release"] and log.events[1].step == 0
    assert log.events[0].robots == ("left", "right")
    assert log.scene["tosses"][0]["target_position"] == [0.0, 0.85, 0.05]
    assert log.robot_description.startswith("<?xml")


def test_plot_writes_every_png(log_path, tmp_path, capsys):
    out = tmp_path / "plots"
    assert main(["plot", str(log_path), "--out", str(out)]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(["left_joints.png", "left_tool_speed.png", "left_tracking.png", "right_joints.png",
                            "right_tool_speed.png", "right_tracking.png", "top_view.png"])
    assert all((out / n).read_bytes().startswith(PNG) for n in names)
    assert capsys.readouterr().out.splitlines() == [str(out / n) for n in
                                                    ["left_joints.png", "left_tool_speed.png", "left_tracking.png",
                                                     "right_joints.png", "right_tool_speed.png",
                                                     "right_tracking.png", "top_view.png"]]


def test_without_matplotlib_plot_fails_before_any_work(tmp_path, capsys, monkeypatch):
    import impactctl.plotting

    monkeypatch.setattr(impactctl.plotting, "matplotlib_available", lambda: False)
    out = tmp_path / "plots"
    assert main(["plot", str(tmp_path / "missing.mcap"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "needs matplotlib" in err and "impactctl[plot]" in err
    assert not out.exists()


def test_not_a_log_is_refused(tmp_path, capsys):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file")
    assert main(["plot", str(bad), "--out", str(tmp_path / "plots")]) == 2
    assert "not a readable MCAP file" in capsys.readouterr().err


def test_landing_is_the_descending_crossing_of_the_target_height():
    t = np.linspace(0.0, 1.0, 101)
    z = 1.0 + 2.0 * t - 4.905 * t ** 2  # up, then down through z = 0.5
    track = Track(t, np.stack([t, 0.5 * t, z], axis=1))
    when, where = landing_point(track, 0.0, 0.5)
    t_exact = (2.0 + np.sqrt(4.0 + 4 * 4.905 * 0.5)) / (2 * 4.905)
    assert abs(when - t_exact) < 1e-3 and abs(where[2] - 0.5) < 1e-12
    assert landing_point(track, 0.0, 5.0) is None  # never that high
