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
from impactctl.recording.scene import ballistic_arc  # noqa: E402
from impactctl.recording.schemas import SCHEMAS, quat_from_matrix, validate  # noqa: E402
from impactctl.spatial import rpy_to_matrix as rpy_matrix  # noqa: E402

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


STATIC = ("/robot_description", "/robot_model", "/objects", "/fixtures", "/scene")


def test_schemas_topics_and_counts(recorded):
    path, task, plan, rec, summary, msgs, meta = recorded
    schemas = {s.name: s for s in summary.schemas.values()}
    assert set(schemas) == set(SCHEMAS)
    assert all(s.encoding == "jsonschema" for s in schemas.values())
    for name, s in schemas.items():
        assert json.loads(s.data) == SCHEMAS[name]
    topics = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
    expected = {"/robot_description": "std_msgs/msg/String", "/robot_model": "foxglove.SceneUpdate",
                "/tf": "foxglove.FrameTransforms", "/objects": "foxglove.SceneUpdate",
                "/fixtures": "foxglove.SceneUpdate", "/scene": "foxglove.SceneUpdate", "/events": "foxglove.Log"}
    for arm in ARMS:
        expected.update({f"/{arm}/joint_states": "impactctl.JointStates",
                         f"/{arm}/joint_reference": "impactctl.JointStates",
                         f"/{arm}/joint_limits": "impactctl.JointLimits", f"/{arm}/tool": "impactctl.ToolState"})
    assert topics == expected
    assert all(ch.message_encoding == "json" for ch in summary.channels.values())
    counts = Counter(t for t, *_ in msgs)
    # 1 s at 1 kHz ticks: /tf at 100 Hz, joint and tool topics at 250 Hz, limits at 10 Hz, static topics once.
    assert counts["/tf"] == 100
    assert all(counts[t] == 1 for t in STATIC)
    for arm in ARMS:
        assert counts[f"/{arm}/joint_states"] == counts[f"/{arm}/joint_reference"] == counts[f"/{arm}/tool"] == 250
        assert counts[f"/{arm}/joint_limits"] == 10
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


def _stamp(data):
    for key in ("transforms", "entities"):
        if key in data:
            return data[key][0]["timestamp"]
    return data.get("timestamp", {"sec": 0, "nsec": 0})


def test_timestamps_and_log_times_agree_and_increase(recorded):
    *_, msgs, _meta = recorded
    last = {}
    for topic, _s, log_time, data in msgs:
        ts = _stamp(data)
        assert ts["sec"] * 1_000_000_000 + ts["nsec"] == log_time
        assert log_time >= last.get(topic, -1)
        last[topic] = log_time
    tf_times = [t for top, _s, t, _d in msgs if top == "/tf"]
    assert np.allclose(np.diff(tf_times), 1e7, atol=2e6)  # 10 ms apart
    assert all(t == 0 for top, _s, t, _d in msgs if top in STATIC)


def _urdf(msgs):
    return next(d for top, _s, t, d in msgs if top == "/robot_description")["data"]


def test_urdf_parses_has_prefixed_names_and_only_embedded_meshes(recorded, cell):
    import xml.etree.ElementTree as ET

    from impactctl.recording.meshes import decode_data_uri, read_glb

    *_, msgs, _meta = recorded
    text = _urdf(msgs)
    assert "package://" not in text and "file://" not in text
    root = ET.fromstring(text)
    links = {e.get("name") for e in root.iter("link")}
    for arm in ARMS:
        assert {f"{arm}_panda_link{i}" for i in range(9)} | {f"{arm}_panda_hand"} <= links
        joints = {e.get("name") for e in root.iter("joint")}
        assert {f"{arm}_panda_joint{i}" for i in range(1, 8)} <= joints
    assert links == {"world"} | {n for n in links if n.startswith(("left_", "right_"))}
    meshes = [m.get("filename") for m in root.iter("mesh")]
    assert len(meshes) == 2 * 11  # link0..link7, the hand and the two fingers, per arm
    for uri in meshes:
        media, data = decode_data_uri(uri)
        assert media == "model/gltf-binary"
        doc, vertices, faces = read_glb(data)
        assert doc["asset"]["version"] == "2.0" and len(faces) >= 100 and len(vertices) >= 50
        assert np.ptp(vertices, axis=0).max() < 0.35  # a link in metres (link5 is the longest, 0.31 m)
    # Kinematics of the logged URDF = the cell's: Pinocchio puts the left hand where the cell does.
    import pinocchio as pin

    model = pin.buildModelFromXML(text)
    data = model.createData()
    q = pin.neutral(model)
    for arm in ARMS:
        for i in range(7):
            q[model.joints[model.getJointId(f"{arm}_panda_joint{i + 1}")].idx_q] = fakes.HOME[i]
    pin.framesForwardKinematics(model, data, q)
    for arm in ARMS:
        T = data.oMf[model.getFrameId(f"{arm}_panda_hand")]
        assert np.allclose(T.homogeneous, cell.arms[arm].link_poses(fakes.HOME)["panda_hand"].homogeneous, atol=1e-12)


def _compose(transforms):
    """World poses (4x4) of every frame reachable from world through the logged transforms."""
    import pinocchio as pin

    rel = {}
    for tr in transforms:
        xyzw = np.array([tr["rotation"][k] for k in "xyzw"])
        T = np.eye(4)
        T[:3, :3] = pin.Quaternion(xyzw[3], *xyzw[:3]).toRotationMatrix()
        T[:3, 3] = [tr["translation"][k] for k in "xyz"]
        rel[tr["child_frame_id"]] = (tr["parent_frame_id"], T)
    world = {"world": np.eye(4)}

    def pose(frame):
        if frame not in world:
            parent, T = rel[frame]
            world[frame] = pose(parent) @ T
        return world[frame]
    for frame in rel:
        pose(frame)
    return world


def test_tf_tree_covers_every_urdf_link_and_matches_fk(recorded, cell):
    import xml.etree.ElementTree as ET

    path, task, plan, rec, summary, msgs, meta = recorded
    links = {e.get("name") for e in ET.fromstring(_urdf(msgs)).iter("link")}
    first = next(d for top, _s, t, d in msgs if top == "/tf")
    children = [tr["child_frame_id"] for tr in first["transforms"]]
    assert len(children) == len(set(children))  # one parent per frame: a tree
    world = _compose(first["transforms"])
    assert links <= set(world) and "parcel" in world
    # t = 0: measured q = reference + 1e-3 (see fakes.drive); every link is where Pinocchio puts it.
    for arm in ARMS:
        q, _, _ = plan.reference(arm, 0.0)
        for link, T in cell.arms[arm].link_poses(q + 1e-3).items():
            assert np.allclose(world[f"{arm}_{link}"], T.homogeneous, atol=1e-12), link
    parents = {tr["child_frame_id"]: tr["parent_frame_id"] for tr in first["transforms"]}
    assert parents["left_panda_link3"] == "left_panda_link2" and parents["left_panda_link0"] == "world"


def test_robot_model_fallback_is_frame_locked_to_logged_links(recorded):
    *_, msgs, _meta = recorded
    first_tf = next(d for top, _s, t, d in msgs if top == "/tf")
    frames = {tr["child_frame_id"] for tr in first_tf["transforms"]}
    ents = next(d for top, _s, t, d in msgs if top == "/robot_model")["entities"]
    models = [m for e in ents for m in e["models"]]
    assert len(models) == 2 * 11
    assert all(e["frame_locked"] and e["frame_id"] in frames for e in ents)
    assert all(m["media_type"] == "model/gltf-binary" and m["data"] and m["url"] == "" for m in models)
    finger = next(e for e in ents if e["frame_id"] == "right_panda_rightfinger")["models"][0]["pose"]["orientation"]
    assert np.allclose([finger[k] for k in "xyzw"], [0.0, 0.0, 1.0, 0.0], atol=1e-12)  # the URDF's rpy (0, 0, pi)


def test_mesh_is_stored_y_up_for_gltf_viewers():
    from impactctl.recording.meshes import TriangleMesh, glb_bytes, read_glb

    mesh = TriangleMesh(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 3.0]]),
                        np.array([[0, 1, 2], [0, 1, 3]]))
    data = glb_bytes(mesh, (1.0, 1.0, 1.0, 1.0))
    doc, zup, faces = read_glb(data)
    assert np.allclose(zup, mesh.vertices) and np.array_equal(faces, mesh.faces)
    # glTF positions are (x, z, -y): +z up in the link frame is +y in the file (Foxglove turns it back).
    assert doc["accessors"][0]["max"] == [1.0, 3.0, 0.0] and doc["accessors"][0]["min"] == [0.0, 0.0, -2.0]


def test_panda_visuals_are_decimated_with_their_colours_and_fall_back_to_collision(cell):
    import xml.etree.ElementTree as ET

    from impactctl.recording.collada import read_dae
    from impactctl.recording.meshes import read_glb
    from impactctl.recording.urdf import _link_visuals, mesh_glb

    arm = cell.arms["left"]
    dae = Path(arm.package_dirs[0]) / "example-robot-data/robots/panda_description/meshes/visual/link1.dae"
    full = sum(len(p.corners) for p in read_dae(dae.read_bytes()))
    doc, vertices, faces = read_glb(mesh_glb(str(dae), (1.0, 1.0, 1.0), (1.0, 1.0, 1.0, 1.0)))
    assert full == 12516 and 300 < len(faces) < full / 5  # decimated
    stl = dae.parent.parent / "collision" / "link1.stl"
    _d, hull, _f = read_glb(mesh_glb(str(stl), (1.0, 1.0, 1.0), (1.0, 1.0, 1.0, 1.0)))
    assert np.allclose(vertices.min(axis=0), hull.min(axis=0), atol=0.01)  # same link, same frame
    assert np.allclose(vertices.max(axis=0), hull.max(axis=0), atol=0.01)
    link = ET.fromstring('<link name="x"><visual><geometry><mesh filename="model.obj"/></geometry></visual>'
                         '<collision><geometry><box size="0.1 0.2 0.3"/></geometry></collision></link>')
    [(src, shape, glb)] = _link_visuals(link, arm, Path("."))
    assert src.tag == "collision" and shape.tag == "box" and glb is None


def test_objects_fixtures_and_plan_topics(recorded):
    *_, msgs, _meta = recorded

    def entities(topic):
        return {e["id"]: e for e in next(d for top, _s, t, d in msgs if top == topic)["entities"]}
    fixtures, objects, overlay = entities("/fixtures"), entities("/objects"), entities("/scene")
    assert set(fixtures) == {"fixture/table", "fixture/container"}
    assert len(fixtures["fixture/table"]["cubes"]) == 1 and len(fixtures["fixture/container"]["cubes"]) == 5
    parcel = objects["object/parcel"]
    assert parcel["frame_id"] == "parcel" and parcel["frame_locked"]
    assert parcel["cubes"][0]["size"] == {"x": 0.2, "y": 0.15, "z": 0.1}
    assert len(overlay["via_points/step0"]["spheres"]) == 2
    arc = overlay["ballistic_arc/step0"]["lines"][0]
    assert arc["type"] == 0 and len(arc["points"]) >= 10
    assert math.isclose(arc["points"][-1]["z"], 0.05, abs_tol=1e-9)  # lands at the target height
    # the parcel frame follows the measured pose (z rises 0.3 m/s in the fake run)
    last = [d for top, _s, t, d in msgs if top == "/tf"][-1]
    z_last = next(tr for tr in last["transforms"] if tr["child_frame_id"] == "parcel")["translation"]["z"]
    assert math.isclose(z_last, 0.05 + 0.3 * 0.99, abs_tol=1e-9)


def test_limits_and_tool_topics(recorded, cell):
    *_, msgs, meta = recorded
    lim = next(d for top, _s, t, d in msgs if top == "/left/joint_limits")
    assert lim["velocity_max"] == [2.175] * 4 + [2.61] * 3
    assert lim["velocity_min"] == [-v for v in lim["velocity_max"]]
    tool = next(d for top, _s, t, d in msgs if top == "/right/tool")
    assert tool["speed_limit"] == 1.7
    q, qd, _ = fakes.make_plan(ARMS).reference("right", 0.0)
    v = cell.arms["right"].jacobian(q)[:3] @ qd
    assert math.isclose(tool["reference_speed"], float(np.linalg.norm(v)), rel_tol=1e-12)
    limits = json.loads(meta["impactctl.limits"]["left"])
    assert limits["a_max"] == [15, 7.5, 10, 12.5, 15, 20, 20] and limits["ee_v_max"] == 1.7
    scene = json.loads(meta["impactctl.scene"]["json"])
    assert scene["tosses"][0]["target_position"] == [0.0, 0.85, 0.05] and scene["tosses"][0]["object"] == "parcel"
    assert {f["name"] for f in scene["fixtures"]} == {"table", "container"}


def test_layout_is_written_next_to_the_log(recorded):
    from impactctl.recording.mcap_ import layout_path

    path, *_rest, summary, msgs, _meta = recorded
    layout = json.loads(layout_path(path).read_text())
    assert layout_path(path).name == "run.layout.json"
    config = layout["configById"]
    assert config["RosOut!impactctl"]["topicToRender"] == "/events"
    assert config["3D!impactctl"]["topics"]["/robot_description"]["visible"] is True
    topics = {ch.topic for ch in summary.channels.values()}
    paths = [p["value"] for c in config.values() for p in c.get("paths", [])]
    assert len(paths) == 2 * (7 * 4 + 3)
    assert {p.split(".")[0] for p in paths} <= topics
    assert "/left/joint_limits.velocity_max[6]" in paths and "/right/joint_states.velocity[0]" in paths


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
    return sorted(p.name for p in directory.iterdir() if p.name not in ("task.yaml", "run.layout.json"))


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


def test_geometry_helpers():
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
