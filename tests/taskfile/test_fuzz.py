"""Fuzzing the task-file front door: any bytes → ``validate`` exits 0, or 2 with ``FILE:LINE:COL``.

Two sources of inputs, both run through the real CLI in process (:func:`impactctl.cli.app.main`):

- documents generated from the models' JSON schemas (the top level, the option sections, objects,
  fixtures, and each registered skill's step model), dumped as YAML;
- mutations of the example ``tasks/*.yaml``: at the byte level (flips, insertions of NUL, control
  characters, a BOM, invalid UTF-8, truncation, repetition) and at the YAML-node level (a value replaced
  by one of another type or range, a key deleted or misspelt, a step repeated, an alias bomb).

``plan`` runs on a few of the valid ones (cheap planner budgets only) and must never end in an internal
error. The default suite runs 500 derandomized cases; ``-m slow`` runs 10^4.
"""

from __future__ import annotations

import contextlib
import copy
import io
import re
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from impactctl.cli.app import main
from impactctl.taskfile import check_taskfile
from impactctl.taskfile.catalogue import skill_checks
from impactctl.taskfile.models import ControllerOptions, FixtureSpec, ObjectSpec, SimOptions
from impactctl.taskfile.planner import PlannerOptions

REPO = Path(__file__).resolve().parents[2]
EXAMPLES = {p.name: p.read_bytes() for p in sorted((REPO / "tasks").glob("*.yaml"))}
NAMES = ["panda", "left", "right", "parcel", "bin", "table", "small", "x"]
COMMON = dict(deadline=None, derandomize=True, database=None, print_blob=True,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                     HealthCheck.filter_too_much, HealthCheck.large_base_example])


# ------------------------------------------------------------------------------------ schema → strategy
def _numbers(schema: dict[str, Any], integer: bool) -> st.SearchStrategy[Any]:
    lo = schema.get("minimum", schema.get("exclusiveMinimum"))
    hi = schema.get("maximum", schema.get("exclusiveMaximum"))
    if integer:
        inside = st.integers(int(lo) if lo is not None else -10, int(hi) if hi is not None else 10_000)
        return st.one_of(inside, st.integers(-2**40, 2**40))
    inside = st.floats(lo if lo is not None else -3.0, hi if hi is not None else 3.0, allow_nan=False,
                       allow_infinity=False)
    return st.one_of(inside, inside, st.floats(allow_nan=False, allow_infinity=False, width=64),
                     st.sampled_from([0.0, -0.0, 1e-300, 5e-324, 1e9, -1e9]))


def from_schema(schema: dict[str, Any], root: dict[str, Any]) -> st.SearchStrategy[Any]:
    """A strategy for values of a pydantic JSON schema (mostly valid, with values at and beyond bounds)."""
    if "$ref" in schema:
        return st.deferred(lambda: from_schema(root["$defs"][schema["$ref"].split("/")[-1]], root))
    for key in ("anyOf", "oneOf"):
        if key in schema:
            return st.one_of([from_schema(s, root) for s in schema[key]])
    if "const" in schema:
        return st.just(schema["const"])
    if "enum" in schema:
        return st.sampled_from(schema["enum"])
    kind = schema.get("type")
    if kind == "object" and "properties" in schema:
        props, required = schema["properties"], set(schema.get("required", ()))
        return st.fixed_dictionaries(
            {k: from_schema(v, root) for k, v in props.items() if k in required},
            optional={k: from_schema(v, root) for k, v in props.items() if k not in required})
    if kind == "object":
        values = schema.get("additionalProperties")
        inner = from_schema(values, root) if isinstance(values, dict) else st.integers()
        return st.dictionaries(st.sampled_from(NAMES), inner, max_size=3)
    if kind == "array":
        if "prefixItems" in schema:
            return st.tuples(*[from_schema(s, root) for s in schema["prefixItems"]]).map(list)
        items = from_schema(schema.get("items", {"type": "number"}), root)
        return st.lists(items, min_size=schema.get("minItems", 0), max_size=min(schema.get("maxItems", 8), 16))
    if kind in ("number", "integer"):
        return _numbers(schema, kind == "integer")
    if kind == "string":
        return st.one_of(st.sampled_from(NAMES), st.text(max_size=12))
    if kind == "boolean":
        return st.booleans()
    if kind == "null":
        return st.none()
    return st.one_of(st.none(), st.integers(), st.text(max_size=5))


def _model(model: Any) -> st.SearchStrategy[Any]:  # noqa: ANN401
    schema = model.model_json_schema()
    return from_schema(schema, schema)


def schema_documents() -> st.SearchStrategy[bytes]:
    steps = st.one_of([_model(cls.Step) for _, cls in sorted(skill_checks().items())])
    doc = st.fixed_dictionaries(
        {"cell": st.sampled_from(["panda", "dual_panda"]), "steps": st.lists(steps, min_size=1, max_size=4)},
        optional={"objects": st.dictionaries(st.sampled_from(NAMES[3:]), _model(ObjectSpec), max_size=2),
                  "fixtures": st.dictionaries(st.sampled_from(NAMES[3:]), _model(FixtureSpec), max_size=2),
                  "planner": _model(PlannerOptions), "controller": _model(ControllerOptions),
                  "sim": _model(SimOptions), "description": st.text(max_size=20)})
    return doc.map(lambda d: yaml.safe_dump(d, allow_unicode=True, sort_keys=False).encode("utf-8"))


# ------------------------------------------------------------------------------------ mutations
SPECIAL = [b"\x00", b"\x07", b"\x1b", b"\x7f", b"\xef\xbb\xbf", b"\xff", b"\xc3", b"\t", b"\r", b"\n", b"\\",
           b"&a ", b"*a", b"!!python/object:os.system ", b"!!binary ", b"<<: ", b"? ", b"- ", b"{", b"]", b"'",
           b'"', b"#", b"%YAML 1.1\n", b"---\n", b"...\n", b"\xe2\x80\xa8", b".nan", b"1e400", b"1e-3"]
WEIRD = [None, True, False, 0, -1, 10**30, 1.5, -1e-300, 1e12, "", "x" * 5000, "1e-3", ".inf", [], {},
         [1, 2], {"a": 1}, [[[[]]]], "panda", "left", "parcel"]


@st.composite
def byte_mutations(draw: st.DrawFn) -> bytes:
    data = bytearray(EXAMPLES[draw(st.sampled_from(sorted(EXAMPLES)))])
    for _ in range(draw(st.integers(1, 4))):
        at = draw(st.integers(0, len(data)))
        op = draw(st.sampled_from(["insert", "flip", "delete", "truncate", "repeat"]))
        if op == "insert":
            data[at:at] = draw(st.one_of(st.sampled_from(SPECIAL), st.binary(min_size=1, max_size=4)))
        elif op == "flip" and at < len(data):
            data[at] = draw(st.integers(0, 255))
        elif op == "delete":
            del data[at:at + draw(st.integers(1, 20))]
        elif op == "truncate":
            del data[at:]
        elif op == "repeat":
            data[at:at] = data[at:at + draw(st.integers(1, 200))] * draw(st.integers(1, 5))
    return bytes(data)


def _paths(value: Any, prefix: tuple = ()) -> list[tuple]:  # noqa: ANN401
    out = [prefix]
    if isinstance(value, dict):
        for k, v in value.items():
            out += _paths(v, prefix + (k,))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            out += _paths(v, prefix + (i,))
    return out


@st.composite
def node_mutations(draw: st.DrawFn) -> bytes:
    data = yaml.safe_load(EXAMPLES[draw(st.sampled_from(sorted(EXAMPLES)))])
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(data) if p]
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = data
        for part in path[:-1]:
            parent = parent[part]
        key = path[-1]
        op = draw(st.sampled_from(["replace", "replace", "delete", "rename", "duplicate", "scale"]))
        if op == "replace":
            value = draw(st.one_of(st.sampled_from(WEIRD), st.floats(allow_nan=False, allow_infinity=False)))
            parent[key] = copy.deepcopy(value)
        elif op == "delete":
            del parent[key]
        elif op == "rename" and isinstance(parent, dict):
            parent[draw(st.sampled_from([f"{key}x", str(key).upper(), 7, "steps", "cell"]))] = parent.pop(key)
        elif op == "duplicate" and isinstance(parent, list):
            parent.insert(key, parent[key])
        elif op == "scale" and isinstance(parent[key], (int, float)) and not isinstance(parent[key], bool):
            parent[key] = parent[key] * draw(st.sampled_from([-1, 0, 2, 10, 1000, 1e-6]))
    text = yaml.safe_dump(data, sort_keys=False)
    if draw(st.booleans()) and "\n" in text:  # an alias bomb or a recursive alias on top
        text = draw(st.sampled_from(['b0: &b0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\n' + "".join(
            f"b{i}: &b{i} [{', '.join([f'*b{i - 1}'] * 10)}]\n" for i in range(1, 7)), "r: &r [*r]\n",
            "m: &m {<<: *m}\n", "? [1, 2]\n: 3\n"])) + text
    return text.encode("utf-8")


# ------------------------------------------------------------------------------------ the property
class _Runner:
    """Runs the CLI in process on one file; plans a few valid, cheap ones."""

    def __init__(self, directory: Path, plan_budget: int) -> None:
        self.path = directory / "fuzz.yaml"
        self.plan_budget = plan_budget
        self.planned = 0

    def cli(self, *args: str) -> tuple[int, str, str]:
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(list(args))
        return code, out.getvalue(), err.getvalue()

    def check(self, data: bytes) -> None:
        self.path.write_bytes(data)
        code, out, err = self.cli("validate", str(self.path))
        assert "Traceback" not in err and "internal error" not in err, err
        if code == 0:
            assert out.startswith(f"{self.path}: valid"), out
            self._maybe_plan()
        else:
            assert code == 2, err
            first = err.splitlines()[0]
            assert re.match(rf"^{re.escape(str(self.path))}:\d+:\d+: \S", first), err

    def _maybe_plan(self) -> None:
        if self.planned >= self.plan_budget:
            return
        task = check_taskfile(self.path).task
        p = task.planner
        if len(task.steps) > 4 or p.time_budget_s > 2.0 or p.shortcut_time_s > 0.3 or p.max_iterations > 5000:
            return
        self.planned += 1
        code, _, err = self.cli("plan", str(self.path), "--json")
        assert code in (0, 1, 2) and "internal error" not in err and "Traceback" not in err, err


@pytest.fixture(scope="module")
def runner(tmp_path_factory: pytest.TempPathFactory) -> _Runner:
    return _Runner(tmp_path_factory.mktemp("fuzz"), plan_budget=2)


@pytest.fixture(scope="module")
def slow_runner(tmp_path_factory: pytest.TempPathFactory) -> _Runner:
    return _Runner(tmp_path_factory.mktemp("fuzz_slow"), plan_budget=20)


INPUTS = st.one_of(schema_documents(), byte_mutations(), node_mutations())


@settings(max_examples=500, **COMMON)
@given(data=INPUTS)
def test_validate_never_fails_internally(runner: _Runner, data: bytes) -> None:
    runner.check(data)


@pytest.mark.slow
@settings(max_examples=10_000, **COMMON)
@given(data=INPUTS)
def test_validate_never_fails_internally_long(slow_runner: _Runner, data: bytes) -> None:
    slow_runner.check(data)


def test_the_generators_reach_past_the_yaml_layer(tmp_path: Path) -> None:
    """The property must see valid files, and schema documents whose steps pass their models."""
    from hypothesis import find

    def checked(data: bytes) -> Any:  # noqa: ANN401
        (tmp_path / "v.yaml").write_bytes(data)
        return check_taskfile(tmp_path / "v.yaml")

    search = settings(database=None, derandomize=True, max_examples=300, deadline=None)
    assert checked(find(node_mutations(), lambda d: checked(d).valid, settings=search)).valid
    doc = find(schema_documents(), lambda d: len(checked(d).steps) >= 2, settings=search)
    assert len(checked(doc).steps) >= 2
