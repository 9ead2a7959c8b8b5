"""The MCAP log read back with mcap's own reader: schemas, topics, counts, payloads, atomicity."""

from __future__ import annotations

import json
import math
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

sys.path.insert(0, str(Path(__file__).parent))
import fakes  # noqa: E402

from impactctl.errors import RecordingError  # noqa: E402
from impactctl.recording import McapRecorder  # noqa: E402
from impactctl.recording.mcap_ import ballistic_arc, container_boxes, rpy_matrix  # noqa: E402
from impactctl.recording.schemas import SCHEMAS, quat_from_matrix, validate  # noqa: E402

ARMS = ("left", "right")


@pytest.fixture(scope="module")
def cell():
    from impactctl.robot import load_robot

    return load_robot("dual_panda")


def _record(tmp_path, cell, n_ticks=1000, **kw):
    task, plan = fakes.make_task(tmp_path), fakes.make_plan(ARMS)
    path = tmp_path / "run.mcap"
    with McapRecorder(path, cell, task, plan, seed=7, **kw) as rec:
        fakes.drive(rec, plan, n_ticks)
    return path, task, plan, rec


def _read(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        msgs = [(ch.topic, sch.name, m.log_time, json.loads(m.data)) for sch, ch, m in reader.iter_messages()]
        f.seek(0)
        meta = {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
    return summary, msgs, meta


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, cell):
    tmp = tmp_path_factory.mktemp("rec")
    path, task, plan, rec = _record(tmp, cell)
    return (path, task, plan, rec) + _read(path)


def test_schemas_topics_and_counts(recorded):
    path, task, plan, rec, summary, msgs, meta = recorded
    schemas = {s.name: s for s in summary.schemas.values()}
    assert set(schemas) == {"foxglove.FrameTransforms", "foxglove.SceneUpdate", "foxglove.Log",
                            "impactctl.JointStates"}
    assert all(s.encoding == "jsonschema" for s in schemas.values())
    for name, s in schemas.items():
        assert json.loads(s.data) == SCHEMAS[name]
    topics = {ch.topic: schemas_by_id for ch in summary.channels.values()
              for schemas_by_id in [summary.schemas[ch.schema_id].name]}
    assert topics == {"/tf": "foxglove.FrameTransforms", "/scene": "foxglove.SceneUpdate", "/events": "foxglove.Log",
                      "/left/joint_states": "impactctl.JointStates", "/left/joint_reference": "impactctl.JointStates",
                      "/right/joint_states": "impactctl.JointStates", "/right/joint_reference": "impactctl.JointStates"}
    assert all(ch.message_encoding == "json" for ch in summary.channels.values())
    counts = Counter(t for t, *_ in msgs)
    # 1 s at 1 kHz ticks: visual topics at 100 Hz, joint topics at 250 Hz, every event once.
    assert abs(counts["/tf"] - 100) <= 1 and abs(counts["/scene"] - 100) <= 1
    for arm in ARMS:
        assert abs(counts[f"/{arm}/joint_states"] - 250) <= 1
        assert abs(counts[f"/{arm}/joint_reference"] - 250) <= 1
    assert counts["/events"] == len(plan.events) == 3
    stats = summary.statistics
    assert stats.message_count == len(msgs)
    by_topic = {summary.channels[cid].topic: n for cid, n in stats.channel_message_counts.items()}
    assert by_topic == dict(counts) == rec.counts


def test_payloads_validate_against_their_schemas(recorded):
    *_, msgs, _meta = recorded
    seen = set()
    for topic, schema, _t, data in msgs:
        if (topic, schema) in seen and topic not in ("/events",):
            continue  # one of each is enough for speed; all share the builders
        seen.add((topic, schema))
        assert validate(SCHEMAS[schema], data) == [], topic


def test_timestamps_and_log_times_agree_and_increase(recorded):
    *_, msgs, _meta = recorded
    last = {}
    for topic, _s, log_time, data in msgs:
        ts = data["timestamp"] if "timestamp" in data else data["transforms"][0]["timestamp"] if "transforms" in data \
            else data["entities"][0]["timestamp"]
        assert ts["sec"] * 1_000_000_000 + ts["nsec"] == log_time
        assert log_time >= last.get(topic, -1)
        last[topic] = log_time
    tf_times = [t for top, _s, t, _d in msgs if top == "/tf"]
    assert np.allclose(np.diff(tf_times), 1e7, atol=2e6)  # 10 ms apart


def test_tf_has_every_link_and_object_and_matches_fk(recorded, cell):
    path, task, plan, rec, summary, msgs, meta = recorded
    first = next(d for top, _s, t, d in msgs if top == "/tf")
    by_child = {tr["child_frame_id"]: tr for tr in first["transforms"]}
    assert all(tr["parent_frame_id"] == "world" for tr in first["transforms"])
    for arm in ARMS:
        links = cell.arms[arm].link_poses(fakes.HOME)
        assert {f"{arm}/{k}" for k in links} <= set(by_child)
    assert "parcel" in by_child
    # t = 0: measured q = reference + 1e-3 (see fakes.drive); the hand frame is where Pinocchio puts it.
    q, _, _ = plan.reference("right", 0.0)
    T = cell.arms["right"].link_poses(q + 1e-3)["panda_hand"]
    tr = by_child["right/panda_hand"]
    assert np.allclose([tr["translation"][k] for k in "xyz"], T.translation, atol=1e-12)
    xyzw = np.array([tr["rotation"][k] for k in "xyzw"])
    assert np.isclose(np.linalg.norm(xyzw), 1.0)
    assert np.allclose(np.abs(xyzw @ quat_from_matrix(T.rotation)), 1.0, atol=1e-12)
    left_base = by_child["left/panda_link0"]["translation"]
    right_base = by_child["right/panda_link0"]["translation"]
    assert left_base != right_base  # arms placed at their own base poses


def test_scene_content(recorded):
    *_, msgs, _meta = recorded
    scene = next(d for top, _s, t, d in msgs if top == "/scene")
    ents = {e["id"]: e for e in scene["entities"]}
    assert len(ents["fixture/table"]["cubes"]) == 1
    assert len(ents["fixture/container"]["cubes"]) == 5
    assert ents["object/parcel"]["cubes"][0]["size"] == {"x": 0.2, "y": 0.15, "z": 0.1}
    assert len(ents["via_points/step0"]["spheres"]) == 2
    arc = ents["ballistic_arc/step0"]["lines"][0]
    assert arc["type"] == 0 and len(arc["points"]) >= 10
    assert math.isclose(arc["points"][-1]["z"], 0.05, abs_tol=1e-9)  # lands at the target height
    assert {"arm/left", "arm/right"} <= set(ents)
    # the parcel cube follows the measured pose (z rises 0.3 m/s in the fake run)
    last = [d for top, _s, t, d in msgs if top == "/scene"][-1]
    z_last = next(e for e in last["entities"] if e["id"] == "object/parcel")["cubes"][0]["pose"]["position"]["z"]
    assert math.isclose(z_last, 0.05 + 0.3 * 0.99, abs_tol=1e-9)


def test_joint_messages(recorded):
    *_, msgs, _meta = recorded
    js = next(d for top, _s, t, d in msgs if top == "/left/joint_states")
    ref = next(d for top, _s, t, d in msgs if top == "/left/joint_reference")
    assert js["name"] == [f"panda_joint{i}" for i in range(1, 8)]
    assert np.allclose(np.array(js["position"]) - ref["position"], 1e-3)
    assert len(js["effort"]) == 7 and ref["effort"] == []


def test_events_and_metadata(recorded):
    path, task, plan, rec, summary, msgs, meta = recorded
    events = [d for top, _s, t, d in msgs if top == "/events"]
    assert [e["level"] for e in events] == [2, 2, 2]
    assert "release" in events[1]["message"] and events[1]["name"].endswith("release")
    m = meta["impactctl"]
    assert m["task_file"] == str(task.source) and m["task_content"] == task.source.read_text()
    assert m["seed"] == "7" and m["impactctl_version"]


def test_rates_are_configurable(tmp_path, cell):
    _path, *_rest, rec = _record(tmp_path, cell, n_ticks=1001, tf_rate_hz=250, joint_rate_hz=500)
    assert rec.counts["/tf"] == 251 and rec.counts["/left/joint_states"] == 501


@pytest.mark.parametrize("kw", [{"tf_rate_hz": 1000}, {"tf_rate_hz": 50}, {"joint_rate_hz": 0},
                                {"compression": "gzip"}])
def test_bad_options_are_refused(tmp_path, cell, kw):
    with pytest.raises(RecordingError):
        McapRecorder(tmp_path / "x.mcap", cell, fakes.make_task(tmp_path), fakes.make_plan(ARMS), **kw)


def _leftovers(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir() if p.name != "task.yaml")


def test_exception_mid_recording_leaves_nothing(tmp_path, cell):
    task, plan = fakes.make_task(tmp_path), fakes.make_plan(ARMS)
    with pytest.raises(RuntimeError, match="mid-run"):
        with McapRecorder(tmp_path / "run.mcap", cell, task, plan) as rec:
            fakes.drive(rec, plan, 1000, fail_at=400)
    assert _leftovers(tmp_path) == []


def test_exception_keeps_an_older_log_untouched(tmp_path, cell):
    old = tmp_path / "run.mcap"
    old.write_bytes(b"previous run")
    task, plan = fakes.make_task(tmp_path), fakes.make_plan(ARMS)
    with pytest.raises(RuntimeError):
        with McapRecorder(old, cell, task, plan) as rec:
            fakes.drive(rec, plan, 100, fail_at=50)
    assert old.read_bytes() == b"previous run" and _leftovers(tmp_path) == ["run.mcap"]


def test_partial_file_is_hidden_while_recording_and_abort_removes_it(tmp_path, cell):
    task, plan = fakes.make_task(tmp_path), fakes.make_plan(ARMS)
    rec = McapRecorder(tmp_path / "run.mcap", cell, task, plan)
    rec.open()
    fakes.drive(rec, plan, 20)
    names = _leftovers(tmp_path)
    assert len(names) == 1 and names[0].startswith(".run.mcap.partial-")
    rec.abort()
    assert _leftovers(tmp_path) == []
    with pytest.raises(RecordingError):
        rec.on_tick(0.5, {}, {}, {})


def test_non_finite_state_is_refused(tmp_path, cell):
    task, plan = fakes.make_task(tmp_path), fakes.make_plan(ARMS)
    q = np.full(7, np.nan)
    with pytest.raises(RecordingError, match="not finite"):
        with McapRecorder(tmp_path / "run.mcap", cell, task, plan) as rec:
            rec.on_tick(0.0, {"left": (q, q, q, q)}, {}, {})
    assert _leftovers(tmp_path) == []


def test_time_going_backwards_is_refused(tmp_path, cell):
    task, plan = fakes.make_task(tmp_path), fakes.make_plan(ARMS)
    with pytest.raises(RecordingError, match="backwards"):
        with McapRecorder(tmp_path / "run.mcap", cell, task, plan) as rec:
            fakes.drive(rec, plan, 5)
            rec.on_tick(0.001, {}, {}, {})


def test_works_with_any_cell_offering_link_poses(tmp_path):
    """The recorder needs only ``cell.arms[a].link_poses(q)`` and ``.fk(q)``."""
    from types import SimpleNamespace

    class Pose:
        def __init__(self, p):
            self.translation, self.rotation = np.asarray(p, dtype=float), np.eye(3)

    class Arm:
        joint_names = tuple(f"j{i}" for i in range(7))

        def link_poses(self, q):
            return {f"link{i}": Pose([0.0, 0.0, 0.1 * i + q[0]]) for i in range(3)}

        def fk(self, q):
            return Pose([0.0, 0.0, 0.3 + q[0]])

    fake = SimpleNamespace(name="fake", arms={"left": Arm(), "right": Arm()})
    path, *_, rec = _record(tmp_path, fake, n_ticks=200)
    _summary, msgs, _meta = _read(path)
    tf = next(d for top, _s, t, d in msgs if top == "/tf")
    assert {tr["child_frame_id"] for tr in tf["transforms"]} == \
        {"left/link0", "left/link1", "left/link2", "right/link0", "right/link1", "right/link2", "parcel"}


def test_geometry_helpers():
    boxes = container_boxes((0.35, 0.35, 0.15), 0.01)
    assert len(boxes) == 5
    # the union of the 5 boxes spans exactly the outer bounding box
    lo = np.min([c - s / 2 for c, s in boxes], axis=0)
    hi = np.max([c + s / 2 for c, s in boxes], axis=0)
    assert np.allclose(lo, [-0.175, -0.175, -0.075]) and np.allclose(hi, [0.175, 0.175, 0.075])
    R = rpy_matrix((0.1, -0.4, 2.0))
    assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
    assert np.allclose(rpy_matrix((0, 0, math.pi / 2)) @ [1, 0, 0], [0, 1, 0])
    # Eq. 9: z(t) = -1/2 g t^2 + vz t + z0; landing on the descending branch at z_land.
    arc = ballistic_arc([0, 0, 1.0], [1.0, 0, 2.0], z_land=0.0)
    T = (2.0 + math.sqrt(4.0 + 2 * 9.81)) / 9.81
    assert np.allclose(arc[-1], [T, 0.0, 0.0], atol=1e-12)
    assert ballistic_arc([0, 0, 0.0], [0, 0, 1.0], z_land=1.0).shape == (0, 3)  # never reaches 1 m
    for R in (rpy_matrix((3.1, 0.2, -1.0)), rpy_matrix((0.0, math.pi, 0.0)), np.diag([-1.0, -1.0, 1.0])):
        x, y, z, w = quat_from_matrix(R)
        Rq = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                       [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                       [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        assert np.allclose(Rq, R, atol=1e-12)


def test_arc_given_by_the_skill_is_drawn_as_is(tmp_path, cell):
    import dataclasses

    task, plan = fakes.make_task(tmp_path), fakes.make_plan(ARMS)
    given = [[0.0, 0.0, 1.0], [0.1, 0.0, 1.1], [0.2, 0.0, 1.0]]
    plan = dataclasses.replace(plan, steps=[dataclasses.replace(plan.steps[0], data={"arc": given})])
    with McapRecorder(tmp_path / "run.mcap", cell, task, plan) as rec:
        fakes.drive(rec, plan, 15)
    _summary, msgs, _meta = _read(tmp_path / "run.mcap")
    ents = {e["id"]: e for e in next(d for top, _s, t, d in msgs if top == "/scene")["entities"]}
    pts = ents["ballistic_arc/step0"]["lines"][0]["points"]
    assert [[p["x"], p["y"], p["z"]] for p in pts] == given
