"""atomic_write_text / atomic_path: the final name holds either the old content or the complete new one."""

from __future__ import annotations

import os

import pytest

from impactctl.atomic import atomic_path, atomic_write_text
from impactctl.errors import RecordingError


def test_write_and_replace(tmp_path):
    p = tmp_path / "report.json"
    atomic_write_text(p, "first")
    atomic_write_text(p, "second")
    assert p.read_text() == "second" and os.listdir(tmp_path) == ["report.json"]
    mask = os.umask(0)
    os.umask(mask)
    assert p.stat().st_mode & 0o777 == 0o666 & ~mask


def test_exception_leaves_nothing(tmp_path):
    p = tmp_path / "plan.json"
    with pytest.raises(ValueError):
        with atomic_path(p) as tmp:
            assert tmp.parent == tmp_path and tmp.name.startswith(".plan.json.partial-")
            tmp.write_text("half")
            raise ValueError("boom")
    assert os.listdir(tmp_path) == []


def test_exception_keeps_old_content(tmp_path):
    p = tmp_path / "plan.json"
    p.write_text("old")
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(p) as tmp:
            tmp.write_text("new")
            raise KeyboardInterrupt
    assert p.read_text() == "old" and os.listdir(tmp_path) == ["plan.json"]


def test_non_text_is_refused_and_leaves_nothing(tmp_path):
    with pytest.raises(RecordingError):
        atomic_write_text(tmp_path / "x.json", b"bytes")  # type: ignore[arg-type]
    assert os.listdir(tmp_path) == []


def test_missing_directory_is_a_recording_error(tmp_path):
    with pytest.raises(RecordingError, match="does not exist"):
        atomic_write_text(tmp_path / "nope" / "x.json", "x")
    with pytest.raises(RecordingError, match="is a directory"):
        atomic_write_text(tmp_path, "x")
