"""`impactctl workspace`: extras and output paths are checked before the (long) sampling starts."""

from __future__ import annotations

from impactctl.cli.app import main


def test_toss_plot_without_matplotlib_fails_before_writing_the_npz(tmp_path, capsys, monkeypatch):
    import impactctl.plotting
    import impactctl.skills.workspace as ws

    monkeypatch.setattr(impactctl.plotting, "matplotlib_available", lambda: False)
    monkeypatch.setattr(ws, "tossing_workspace", lambda *a, **k: (_ for _ in ()).throw(AssertionError("ran")))
    npz, png = tmp_path / "ws.npz", tmp_path / "ws.png"
    assert main(["workspace", "--toss", "--out", str(npz), "--plot", str(png)]) == 2
    err = capsys.readouterr().err
    assert "--plot needs matplotlib" in err and "impactctl[plot]" in err
    assert sorted(tmp_path.iterdir()) == []


def test_unwritable_outputs_fail_before_sampling(tmp_path, capsys, monkeypatch):
    import impactctl.skills.workspace as ws

    monkeypatch.setattr(ws, "tossing_workspace", lambda *a, **k: (_ for _ in ()).throw(AssertionError("ran")))
    assert main(["workspace", "--toss", "--out", str(tmp_path / "no" / "ws.npz")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["workspace", "--toss", "--plot", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err
    assert main(["workspace", "--plot", str(tmp_path / "ws.png")]) == 2
    assert "need --toss" in capsys.readouterr().err
