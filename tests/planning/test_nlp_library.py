"""Compiled NLP libraries (impactctl.planning.nlp_library): the same IPOPT iterates as the interpreted
functions, one compilation per problem, a clear error without a compiler."""

from __future__ import annotations

import shutil
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from impactctl.errors import RobotModelError
from impactctl.planning import nlp_library
from impactctl.planning.nlp_library import CACHE_ENV, COMPILE_ENV, ipopt_solver, library_path

OPTS: dict[str, str | int | float | bool] = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False}
HAS_CC = shutil.which("cc") is not None


def problem(scale: float = 100.0) -> dict[str, ca.SX]:
    """A parametric Rosenbrock valley inside a disc: nonlinear objective, constraint and Hessian."""
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 2)
    f = scale * (x[1] - x[0] ** 2) ** 2 + (p[0] - x[0]) ** 2 + ca.sin(p[1] * x[1])
    return {"x": x, "p": p, "f": f, "g": ca.sumsqr(x)}


def solve(solver: ca.Function) -> tuple[np.ndarray, int]:
    sol = solver(x0=[-1.2, 1.0], p=[1.0, 0.3], lbg=0.0, ubg=1.5)
    return np.asarray(sol["x"]).ravel(), int(solver.stats()["iter_count"])


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    return tmp_path


def test_interpreted_unless_enabled(cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(COMPILE_ENV, raising=False)
    _, iters = solve(ipopt_solver("t", problem(), OPTS))
    assert iters > 5
    assert list(cache.glob("*.so")) == []


@pytest.mark.skipif(not HAS_CC, reason="needs a C compiler (cc)")
def test_compiled_library_gives_the_same_iterates_and_is_compiled_once(cache: Path,
                                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(COMPILE_ENV, raising=False)
    x_ref, it_ref = solve(ipopt_solver("t", problem(), OPTS))
    monkeypatch.setenv(COMPILE_ENV, "1")
    x, it = solve(ipopt_solver("t", problem(), OPTS))
    assert it == it_ref
    np.testing.assert_array_equal(x, x_ref)  # bit for bit: the same expressions, evaluated in the same order
    assert [p.name for p in cache.glob("*.so")] == [library_path("t", problem()).name]

    def no_compile(*args: object) -> None:
        raise AssertionError("compiled again")

    monkeypatch.setattr(nlp_library, "_compile", no_compile)
    x2, _ = solve(ipopt_solver("t", problem(), {**OPTS, "ipopt.max_iter": 3}))  # same library, other options
    assert not np.array_equal(x2, x_ref)


def test_the_key_follows_the_problem(cache: Path) -> None:
    assert library_path("t", problem()) == library_path("t", problem())
    assert library_path("t", problem()) != library_path("t", problem(scale=50.0))


def test_without_a_compiler_an_error_names_the_fix(cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(COMPILE_ENV, "1")
    monkeypatch.setenv("CC", str(cache / "no-such-compiler"))
    with pytest.raises(RobotModelError, match=COMPILE_ENV):
        ipopt_solver("t", problem(), OPTS)
    assert list(cache.glob("*.so")) == []
    assert [p for p in cache.iterdir() if p.is_dir()] == []  # the sources went with their temporary directory


@pytest.mark.parametrize("value", ["true", "yes", "2", "on"])
def test_a_switch_value_other_than_0_or_1_is_refused_naming_the_variable(value: str,
                                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(COMPILE_ENV, value)
    with pytest.raises(RobotModelError, match=f"{COMPILE_ENV} = '{value}' is neither 0 nor 1") as err:
        ipopt_solver("t", problem(), OPTS)
    assert err.value.exit_code == 2


def test_a_cache_that_cannot_be_created_is_an_error_naming_the_variable(tmp_path: Path,
                                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv(COMPILE_ENV, "1")
    monkeypatch.setenv(CACHE_ENV, str(blocker / "cache"))
    with pytest.raises(RobotModelError, match="cannot create the NLP library cache") as err:
        ipopt_solver("t", problem(), OPTS)
    assert CACHE_ENV in str(err.value.hint)
