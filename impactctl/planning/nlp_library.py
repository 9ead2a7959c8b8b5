"""IPOPT solvers whose NLP functions are compiled C, cached on disk and shared by processes.

CasADi evaluates an SX problem's functions (objective, constraints, their gradient, Jacobian and the
Lagrangian's Hessian) in its virtual machine. The same functions as C code (``casadi.CodeGenerator``),
compiled into a shared library and loaded by ``casadi.nlpsol(name, "ipopt", library, opts)``, evaluate the
same expressions in the same order: IPOPT takes the same iterates bit for bit, and the release NLP of a
two-arm toss (:mod:`impactctl.skills.toss_nlp`) spends ~20 % less CPU per solve. Compiling that NLP takes
~20 s (gcc ``-O1``), far more than a plan, so a library is compiled once per machine and kept:

* **Opt-in**: only when the environment variable ``IMPACTCTL_COMPILED_NLP`` is ``1`` (``benchmarks/run.py
  --compiled-nlp`` sets it); otherwise :func:`ipopt_solver` is ``casadi.nlpsol`` on the expressions.
* **Keyed by the problem**: the file name holds a SHA-256 of the problem's serialised functions (x, p -> f,
  g), the CasADi version and the compiler flags; a changed NLP, CasADi or flag gets a new library.
* **Where**: ``$IMPACTCTL_CACHE_DIR``, else ``$XDG_CACHE_HOME/impactctl``, else ``~/.cache/impactctl``.
* **Processes**: one compiles while the others wait on a file lock; a library appears under its name only
  complete (written aside, then renamed).

Errors (a missing compiler, a failed compilation) are :class:`~impactctl.errors.RobotModelError` naming the
command and the fix; nothing half-written stays in the cache.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import shlex
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

from impactctl.errors import RobotModelError

__all__ = ["CFLAGS", "COMPILE_ENV", "compiled_enabled", "ipopt_solver", "library_cache_dir", "library_path"]

#: Environment variable that switches compiled NLP libraries on (value ``1``).
COMPILE_ENV = "IMPACTCTL_COMPILED_NLP"
#: Environment variable naming the cache directory (overrides the XDG default).
CACHE_ENV = "IMPACTCTL_CACHE_DIR"
#: Compiler flags: -O1 gives most of -O2's speed at under half its compile time (~20 s for the two-arm NLP).
CFLAGS = ("-fPIC", "-shared", "-O1")


def compiled_enabled() -> bool:
    """Whether :func:`ipopt_solver` uses compiled libraries (``IMPACTCTL_COMPILED_NLP=1``; ``0`` or unset:
    interpreted). Any other value is refused: a ``true`` or ``yes`` would otherwise switch nothing on."""
    value = os.environ.get(COMPILE_ENV, "0").strip()
    if value not in ("", "0", "1"):
        raise RobotModelError(f"environment variable {COMPILE_ENV} = {value!r} is neither 0 nor 1",
                              hint=f"set {COMPILE_ENV}=1 for compiled NLP functions, 0 (or unset it) for the "
                                   "interpreted ones")
    return value == "1"


def library_cache_dir() -> Path:
    """The directory of the compiled libraries (module doc), created when missing."""
    base = os.environ.get(CACHE_ENV)
    if base:
        path = Path(base)
    else:
        xdg = os.environ.get("XDG_CACHE_HOME")
        path = (Path(xdg) if xdg else Path.home() / ".cache") / "impactctl"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise RobotModelError(f"cannot create the NLP library cache {path}: {err.strerror or err}",
                              hint=f"set {CACHE_ENV} to a writable directory, or unset {COMPILE_ENV}") from err
    return path


def library_path(name: str, problem: dict[str, ca.SX]) -> Path:
    """Where the compiled library of ``problem`` (keys x, p, f, g) is kept: its name carries the key."""
    fn = _oracle(problem)
    digest = hashlib.sha256()
    for part in (ca.CasadiMeta.version(), " ".join(CFLAGS), fn.serialize()):
        digest.update(part.encode())
    return library_cache_dir() / f"{name}-{digest.hexdigest()[:24]}.so"


def ipopt_solver(name: str, problem: dict[str, ca.SX], opts: dict[str, str | int | float | bool]) -> ca.Function:
    """``casadi.nlpsol(name, "ipopt", problem, opts)``; with compiled libraries on, the same solver over the
    problem's compiled functions (compiled on the first use on this machine, module doc)."""
    if not compiled_enabled():
        return ca.nlpsol(name, "ipopt", problem, opts)
    path = library_path(name, problem)
    if not path.exists():
        with open(path.with_suffix(".lock"), "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # another process may be compiling it: wait, then look again
            if not path.exists():
                _compile(ca.nlpsol(name, "ipopt", problem, opts), _oracle(problem), path)
    return ca.nlpsol(name, "ipopt", str(path), opts)


def _oracle(problem: dict[str, ca.SX]) -> ca.Function:
    """The problem's function nlp: (x, p) -> (f, g), which a library needs beside the solver's derivatives."""
    return ca.Function("nlp", [problem["x"], problem["p"]], [problem["f"], problem["g"]],
                       ["x", "p"], ["f", "g"])


def _compile(solver: ca.Function, oracle: ca.Function, path: Path) -> None:
    """Generates the problem's and the solver's functions as C (``casadi.CodeGenerator``) and compiles them
    into ``path`` (written aside, then renamed)."""
    compiler = os.environ.get("CC", "cc")
    with tempfile.TemporaryDirectory(dir=path.parent) as tmp:
        gen = ca.CodeGenerator(f"{path.stem.replace('-', '_')}.c", {"with_header": False})
        gen.add(oracle)
        for fname in solver.get_function():  # nlp_f, nlp_g, nlp_grad_f, nlp_jac_g, nlp_hess_l, ...
            gen.add(solver.get_function(fname))
        source = Path(gen.generate(f"{tmp}/"))
        built = Path(tmp) / path.name
        cmd = [compiler, *CFLAGS, str(source), "-o", str(built)]
        try:
            done = subprocess.run(cmd, capture_output=True, text=True, check=False)
        except FileNotFoundError as err:
            raise RobotModelError(f"no C compiler '{compiler}' to compile the NLP library {path.name}",
                                  hint=f"install one (gcc), set CC, or unset {COMPILE_ENV}") from err
        if done.returncode != 0:
            raise RobotModelError(f"compiling the NLP library failed: {shlex.join(cmd)}: {done.stderr[-500:]}",
                                  hint=f"unset {COMPILE_ENV} to use the interpreted functions")
        os.replace(built, path)
