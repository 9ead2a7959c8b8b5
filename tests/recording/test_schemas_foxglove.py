"""The JSON schemas carry Foxglove's names and required fields, and the validator catches bad payloads."""

from __future__ import annotations

import json
import math

import pytest

from impactctl.recording import schemas as S


def test_names_and_required_fields_match_foxglove():
    ft = S.FRAME_TRANSFORMS["properties"]["transforms"]["items"]
    assert S.FRAME_TRANSFORMS["title"] == "foxglove.FrameTransforms" and ft["title"] == "foxglove.FrameTransform"
    assert ft["required"] == ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"]
    assert ft["properties"]["rotation"]["required"] == ["x", "y", "z", "w"]
    assert S.SCENE_UPDATE["required"] == ["deletions", "entities"]
    ent = S.SCENE_UPDATE["properties"]["entities"]["items"]
    assert ent["required"] == ["timestamp", "frame_id", "id", "lifetime", "frame_locked", "metadata", "arrows",
                               "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"]
    assert ent["properties"]["cubes"]["items"]["required"] == ["pose", "size", "color"]
    assert ent["properties"]["lines"]["items"]["required"] == ["type", "pose", "thickness", "scale_invariant",
                                                               "points", "color", "colors", "indices"]
    assert S.LOG["required"] == ["timestamp", "level", "message", "name", "file", "line"]
    assert [alt["const"] for alt in S.LOG["properties"]["level"]["oneOf"] if alt["title"] == "INFO"] == [2]
    assert S.JOINT_STATES["required"] == ["timestamp", "name", "position", "velocity", "acceleration", "effort"]
    model = ent["properties"]["models"]["items"]
    assert model["title"] == "foxglove.ModelPrimitive"
    assert model["required"] == ["pose", "scale", "color", "override_color", "url", "media_type", "data"]
    assert S.STRING["title"] == "std_msgs/msg/String" and S.STRING["required"] == ["data"]
    assert set(S.SCHEMAS) == {"foxglove.FrameTransforms", "foxglove.SceneUpdate", "foxglove.Log",
                              "impactctl.JointStates", "impactctl.JointLimits", "impactctl.ToolState",
                              "std_msgs/msg/String"}
    for name in S.SCHEMAS:
        assert json.loads(S.schema_bytes(name))["title"] == name


def test_builders_produce_valid_messages():
    ns = 1_234_567_891
    assert S.stamp(ns) == {"sec": 1, "nsec": 234_567_891}
    tf = {"transforms": [S.frame_transform(ns, "world", "a", (1, 2, 3), (0, 0, 0, 1))]}
    assert S.validate(S.FRAME_TRANSFORMS, tf) == []
    ent = S.entity(ns, "world", "e", cubes=[S.cube((0, 0, 0), (0, 0, 0, 1), (1, 1, 1), (1, 0, 0, 1))],
                   spheres=[S.sphere((0, 0, 0), 0.1, (0, 1, 0, 1))],
                   lines=[S.line_strip([(0, 0, 0), (1, 1, 1)], 0.01, (0, 0, 1, 1))], metadata={"k": "v"})
    assert S.validate(S.SCENE_UPDATE, {"deletions": [], "entities": [ent]}) == []
    assert S.validate(S.LOG, S.log(ns, "hello", "impactctl")) == []
    assert S.validate(S.JOINT_STATES, S.joint_states(ns, ["j"], [0.1], [0.2], [0.3])) == []


@pytest.mark.parametrize("mutate, expected", [
    (lambda m: m.pop("file"), "missing required field 'file'"),
    (lambda m: m.update(level=7), "is not one of"),
    (lambda m: m.update(level=True), "is not one of"),
    (lambda m: m["timestamp"].update(nsec=1_000_000_000), "maximum"),
    (lambda m: m["timestamp"].update(sec=-1), "minimum"),
    (lambda m: m.update(line=1.5), "expected integer"),
    (lambda m: m.update(message=3), "expected a string"),
])
def test_validator_catches_bad_log(mutate, expected):
    msg = S.log(10, "x", "n")
    mutate(msg)
    problems = S.validate(S.LOG, msg)
    assert problems and expected in problems[0]


def test_validator_catches_bad_nested_and_non_finite_numbers():
    tf = {"transforms": [S.frame_transform(0, "world", "a", (1, 2, 3), (0, 0, 0, 1))]}
    del tf["transforms"][0]["rotation"]["w"]
    tf["transforms"][0]["translation"]["x"] = math.nan
    problems = S.validate(S.FRAME_TRANSFORMS, tf)
    assert any("rotation: missing required field 'w'" in p for p in problems)
    assert any("translation.x: nan is not finite" in p for p in problems)
    assert S.validate(S.SCENE_UPDATE, {"deletions": []}) == ["$: missing required field 'entities'"]
