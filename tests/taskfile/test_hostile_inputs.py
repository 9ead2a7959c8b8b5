"""Hostile bytes as a task file: ``validate`` exits 2 with one located message, or 0 — never an internal
error (issue: reliability). Also the physics checks that need no planning: payload and grip."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import pytest

from impactctl.cli.app import main
from impactctl.taskfile import MAX_BYTES, check_taskfile

MOVE = b"  - {skill: move, robot: panda, q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]}\n"
VALID = b"cell: panda\nsteps:\n" + MOVE
LAUGHS = b"".join([b'l0: &l0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]\n'] + [
    f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 9)}]\n".encode() for i in range(1, 9)]) + b"cell: panda\nsteps: *l8\n"

#: name -> (bytes, expected (line, column) of the first problem, a substring of its message)
CASES: dict[str, tuple[bytes, tuple[int, int], str]] = {
    "nul": (b"cell: panda\x00\nsteps: []\n", (1, 12), "NUL character U+0000 is not allowed"),
    "control": (b"cell: panda\nsteps:\n  - {skill: move\x07}\n", (3, 17), "control character U+0007"),
    "escape_nul_in_cell": (b'cell: "pan\\0da"\nsteps:\n' + MOVE, (1, 7), "must be a cell name or a path"),
    "latin1": ("cell: pand\xe4\n".encode("latin-1"), (1, 11), "not UTF-8 text (byte 0xe4)"),
    "utf16": ("cell: panda\n".encode("utf-16"), (1, 1), "not UTF-8 text (byte 0xff)"),
    "invalid_after_bom": (b"\xef\xbb\xbfcell: \xff\n", (1, 7), "not UTF-8 text (byte 0xff)"),
    "deep_flow": (b"cell: panda\nsteps: " + b"[" * 5000 + b"]" * 5000 + b"\n", (2, 71), "nested deeper than 64"),
    "deep_block": (b"".join(b"  " * i + b"a:\n" for i in range(200)), (64, 127), "nested deeper than 64"),
    "billion_laughs": (LAUGHS, (1, 59), "aliases repeat more than 100000 values"),
    "recursive_alias": (b"cell: panda\nsteps: &a [*a]\n", (2, 8), "nested deeper than 64 levels (a recursive"),
    "python_tag": (b"cell: !!python/object/apply:os.system ['true']\nsteps: []\n", (1, 7), "tag"),
    "unknown_scalar_tag": (b"cell: !foo panda\nsteps: []\n", (1, 7), "could not determine a constructor"),
    "bad_timestamp": (b"cell: panda\nsteps:\n  - {skill: move, robot: panda, label: !!timestamp x, q: [0]}\n", (3, 40),
                      "cannot read 'x' as tag:yaml.org,2002:timestamp"),
    "huge_int": (b"cell: panda\nplanner: {max_iterations: " + b"9" * 5000 + b"}\nsteps:\n" + MOVE, (2, 27),
                 "cannot read"),
    "non_string_keys": (b"[1, 2]: a\ncell: panda\nsteps:\n" + MOVE, (1, 1), "a mapping key must be a plain scalar"),
    "int_key": (b"1: a\ncell: panda\nsteps:\n" + MOVE, (1, 1), "unknown key '1'"),
    "long_string": (b"cell: " + b"x" * 1_000_000 + b"\nsteps:\n" + MOVE, (1, 7), "(1000000 characters)"),
    "huge_file": (b"#" * (MAX_BYTES + 1), (1, 1), "larger than 8 MB"),
    "two_documents": (VALID + b"---\n" + VALID, (4, 1), "expected a single document"),
    "out_of_range_number": (b"cell: panda\nsteps:\n  - {skill: move, robot: panda, "
                            b"pose: {position: [1.0e+300, 0, 0]}}\n",
                            (3, 51), "out of range"),
    "set_tag": (b"cell: panda\nsteps: !!set {a, b}\n", (2, 8), "the tag 'tag:yaml.org,2002:set' is not allowed"),
}


def _validate(path: Path) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["validate", str(path)])
    return code, out.getvalue(), err.getvalue()


@pytest.mark.parametrize("name", sorted(CASES))
def test_hostile_bytes_are_located(tmp_path, name):
    data, (line, col), text = CASES[name]
    path = tmp_path / f"{name}.yaml"
    path.write_bytes(data)
    code, out, err = _validate(path)
    assert code == 2 and out == "", err
    first = err.splitlines()[0]
    assert first.startswith(f"{path}:{line}:{col}: "), first[:300]
    assert text in first, first[:300]
    assert "Traceback" not in err and "internal error" not in err


@pytest.mark.parametrize("data", [b"\xef\xbb\xbf" + VALID, VALID.replace(b"\n", b"\r\n"),
                                  b"cell: panda\nsteps:\n" + MOVE * 10_000,
                                  b"cell: panda\nobjects:\n  p: {size: [0.1, 0.1, 0.1], mass: 1e-1, "
                                  b"pose: {position: [0.5, 0, 0.05]}}\nsteps:\n" + MOVE],
                         ids=["bom", "crlf", "10^4 steps", "exponent without dot"])
def test_unusual_but_valid_files(tmp_path, data):
    path = tmp_path / "t.yaml"
    path.write_bytes(data)
    code, out, err = _validate(path)
    assert code == 0, err[:500]
    assert out.startswith(f"{path}: valid")


def test_ten_thousand_steps_with_an_error_at_the_end(tmp_path):
    path = tmp_path / "t.yaml"
    path.write_bytes(b"cell: panda\nsteps:\n" + MOVE * 10_000 + b"  - {skill: mvoe, robot: panda}\n")
    code, _, err = _validate(path)
    assert code == 2
    assert re.match(rf"^{re.escape(str(path))}:10003:13: steps\[10000\]\.skill: unknown skill 'mvoe' .*did you mean "
                    "'move'", err)


# ------------------------------------------------------------------------------------ physics at validate
def _errors(tmp_path: Path, text: str) -> list[tuple[int, int, str, str]]:
    path = tmp_path / "t.yaml"
    path.write_text(text, encoding="utf-8")
    return [(e.line, e.column, e.path, e.message) for e in check_taskfile(path).errors]


def test_parcel_heavier_than_the_arm_payload(tmp_path):
    got = _errors(tmp_path, """\
cell: panda
objects:
  brick: {size: [0.1, 0.08, 0.06], mass: 15.0, pose: {position: [0.45, -0.15, 0.03]}}
steps:
  - {skill: pick, robot: panda, object: brick}
""")
    assert [(line, col, path) for line, col, path, _ in got] == [(5, 41, "steps[0].object")]
    assert "'brick' weighs 15 kg, more than the step's arms can carry: payload 3 kg (panda) = 3 kg" in got[0][3]
    assert "use an object of at most 3 kg (objects.brick.mass)" in got[0][3]


def test_object_held_at_the_start_heavier_than_the_payload(tmp_path):
    got = _errors(tmp_path, """\
cell: panda
objects:
  brick: {size: [0.1, 0.08, 0.06], mass: 3.5, held_by: panda}
steps:
  - {skill: toss, robot: panda, object: brick, target: {position: [0.9, 0.0, 0.0]}}
""")
    assert [(line, col, path) for line, col, path, _ in got] == [(3, 42, "objects.brick.mass")]
    assert "3.5 kg is more than arm 'panda' can carry: its payload is 3 kg" in got[0][3]


@pytest.mark.parametrize("mass, ok", [(5.9, True), (6.1, False)])
def test_two_arm_carry_uses_both_payloads(tmp_path, mass, ok):
    got = _errors(tmp_path, f"""\
cell: dual_panda
objects:
  parcel: {{size: [0.3, 0.2, 0.15], mass: {mass}, friction: 1.0, pose: {{position: [0.5, 0.0, 0.075]}}}}
steps:
  - {{skill: grab, robots: [left, right], object: parcel, squeeze_force: 80.0}}
""")
    payload = [e for e in got if "payload" in e[3]]
    if ok:
        assert payload == []
    else:
        assert [(e[2], e[3].split(":")[0]) for e in payload] == [
            ("steps[0].object", f"'parcel' weighs {mass:g} kg, more than the step's arms can carry")]
        assert "3 kg (left) + 3 kg (right) = 6 kg" in payload[0][3]


@pytest.mark.parametrize("squeeze, ok", [(60.0, True), (50.0, False)])
def test_grip_needs_friction_with_a_margin(tmp_path, squeeze, ok):
    # 2 μ F >= 1.5 m (g + a): 1.5 * 2.0 kg * (9.81 + 3.0) m/s^2 = 38.43 N; μ = 0.35 -> F >= 54.9 N
    got = _errors(tmp_path, f"""\
cell: dual_panda
objects:
  parcel: {{size: [0.3, 0.2, 0.15], mass: 2.0, friction: 0.35, pose: {{position: [0.5, 0.0, 0.075]}}}}
steps:
  - {{skill: grab, robots: [left, right], object: parcel, squeeze_force: {squeeze}}}
""")
    if ok:
        assert got == []
    else:
        assert [(line, path) for line, _, path, _ in got] == [(5, "steps[0].squeeze_force")]
        assert "needs 2 μ F >= 1.5 m (g + a) = 38.43 N): set squeeze_force >= 54.9 N" in got[0][3]
