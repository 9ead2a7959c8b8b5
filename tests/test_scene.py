"""impactctl.scene: one decomposition of fixtures into collision boxes, the ground, point queries."""

from types import SimpleNamespace

import numpy as np
import pytest

from impactctl import scene
from impactctl.spatial import rpy_to_matrix, transform


def fixture(kind, size, position, rpy=(0.0, 0.0, 0.0), wall=None):
    return SimpleNamespace(kind=kind, size=size, wall=wall, pose=SimpleNamespace(position=position, rpy=rpy))


def test_container_parts_tile_walls_and_floor_exactly():
    size, wall = np.array([0.35, 0.3, 0.15]), 0.01
    parts = scene.fixture_boxes("bin", "container", size, np.eye(4), wall)
    assert [p.name for p in parts] == ["bin/floor", "bin/wall+x", "bin/wall-x", "bin/wall+y", "bin/wall-y"]
    lo = np.min([p.pose[:3, 3] - p.half_extents for p in parts], axis=0)
    hi = np.max([p.pose[:3, 3] + p.half_extents for p in parts], axis=0)
    np.testing.assert_allclose(lo, -size / 2, atol=1e-15)
    np.testing.assert_allclose(hi, size / 2, atol=1e-15)
    vol = sum(np.prod(p.size) for p in parts)
    inner = (size[0] - 2 * wall) * (size[1] - 2 * wall) * (size[2] - wall)
    assert vol == pytest.approx(np.prod(size) - inner, rel=1e-12)  # no overlaps, no gaps


def test_fixture_pose_is_the_bounding_box_centre():
    fx = {"bin": fixture("container", (0.4, 0.3, 0.2), (0.5, 0.1, 0.3), rpy=(0.0, 0.0, np.pi / 2), wall=0.02)}
    floor = scene.scene_boxes(fx)[0]
    # floor plate at the bottom of the box centred at z = 0.3, 0.2 high; rotated 90 deg about z
    np.testing.assert_allclose(floor.pose[:3, 3], [0.5, 0.1, 0.3 - 0.1 + 0.01], atol=1e-15)
    np.testing.assert_allclose(floor.pose[:3, :3], rpy_to_matrix([0.0, 0.0, np.pi / 2]), atol=1e-15)
    wall = scene.scene_boxes(fx)[1]  # +x wall: along the world +y after the rotation
    np.testing.assert_allclose(wall.pose[:3, 3], [0.5, 0.1 + 0.19, 0.31], atol=1e-15)


def test_ground_is_zero_or_the_bottom_of_the_lowest_fixture():
    assert scene.ground_height({}) == 0.0
    assert scene.ground_height({"t": fixture("box", (1.0, 1.0, 0.4), (0.5, 0.0, 0.2))}) == pytest.approx(0.0)
    low = fixture("container", (0.4, 0.4, 0.3), (0.6, 0.0, -0.25), wall=0.01)
    assert scene.ground_height({"bin": low}) == pytest.approx(-0.4)
    tilted = fixture("box", (0.2, 0.2, 0.2), (0.0, 0.0, 0.0), rpy=(np.pi / 4, 0.0, 0.0))
    assert scene.ground_height({"b": tilted}) == pytest.approx(-0.1 * np.sqrt(2))
    g = scene.ground_box(-0.4)
    assert g.name == scene.GROUND
    assert g.pose[2, 3] + g.half_extents[2] == pytest.approx(-0.4)


def test_point_queries():
    fx = {"table": fixture("box", (0.8, 1.0, 0.4), (0.6, 0.0, 0.2)),
          "bin": fixture("container", (0.3, 0.3, 0.2), (-0.5, 0.0, 0.1), wall=0.01)}
    assert scene.point_in_fixtures([0.6, 0.0, 0.3], fx) == "table"
    assert scene.point_in_fixtures([0.6, 0.0, 0.45], fx) is None
    assert scene.point_in_fixtures([0.6, 0.0, 0.45], fx, margin=0.06) == "table"
    assert scene.point_in_fixtures([-0.5, 0.0, 0.1], fx) is None  # inside the open bin: free space
    assert scene.point_in_fixtures([-0.5 + 0.145, 0.0, 0.1], fx) == "bin/wall+x"
    assert scene.point_in_fixtures([-0.5, 0.0, 0.005], fx) == "bin/floor"
    assert scene.below_ground([0.0, 0.0, -0.02], fx) == pytest.approx(0.02)
    assert scene.below_ground([0.0, 0.0, 0.01], fx) is None
    assert scene.below_ground([0.0, 0.0, 0.01], fx, margin=0.025) == pytest.approx(0.015)


def test_box_contains_respects_rotation():
    box = scene.SceneBox("b", "b", np.array([1.0, 0.1, 0.1]), transform(rpy_to_matrix([0, 0, np.pi / 2]), [0, 0, 0]))
    assert scene.box_contains(box, [0.0, 0.45, 0.0])
    assert not scene.box_contains(box, [0.45, 0.0, 0.0])


def test_support_height_is_the_highest_surface_below():
    from impactctl.taskfile import parse_taskfile

    task = parse_taskfile("""\
cell: panda
fixtures:
  table: {kind: box, size: [0.4, 0.4, 0.02], pose: {position: [0.5, 0.0, -0.01]}}
  bin: {kind: container, size: [0.3, 0.3, 0.15], wall: 0.01, pose: {position: [0.2, 0.75, -0.2]}}
steps:
  - {skill: move, robot: panda, q: [0, -0.785, 0, -2.356, 0, 1.571, 0.785]}
""")
    # inside the bin at its rim plane: the floor's top (bottom -0.275 + 0.01)
    assert scene.support_height([0.2, 0.75, -0.125], task.fixtures) == pytest.approx(-0.265, abs=1e-12)
    assert scene.support_height([0.5, 0.1, 0.3], task.fixtures) == pytest.approx(0.0, abs=1e-12)  # the table
    # beside everything: the ground (here the bin's bottom, below the base's z = 0)
    assert scene.support_height([-0.5, -0.5, 0.3], task.fixtures) == pytest.approx(-0.275, abs=1e-12)
    # under the table, not on it
    assert scene.support_height([0.5, 0.0, -0.1], task.fixtures) == pytest.approx(-0.275, abs=1e-12)


def test_an_object_whose_centre_overhangs_the_table_edge_is_not_supported():
    """Regression (fidelity pick_toss, seed 0): a parcel placed with its centre 9 mm past the table's edge tipped
    off it in the simulation while the planner took it as resting, and the toss missed by 8 cm."""
    from impactctl.taskfile import parse_taskfile

    task = parse_taskfile("""
cell: panda
objects:
  p: {size: [0.09, 0.09, 0.1], mass: 0.9, pose: {position: [0.5, 0.309, 0.05]}}
fixtures:
  table: {kind: box, size: [0.40, 0.60, 0.02], pose: {position: [0.5, 0.0, -0.01]}}
steps:
  - {skill: pick, robot: panda, object: p}
""".replace("0.309", "0.29"))
    obj, fixtures = task.objects["p"], task.fixtures
    assert scene.object_problems("p", obj.size, obj.pose, fixtures) == []  # centre over the table: it rests
    over = obj.pose.model_copy(update={"position": (0.5, 0.309, 0.05)})
    (msg,) = scene.object_problems("p", obj.size, over, fixtures)
    assert "is not supported" in msg and "z = -0.020 m" in msg


def test_a_parcel_stacked_on_a_parcel_is_supported():
    from impactctl.taskfile import parse_taskfile

    task = parse_taskfile("""
cell: panda
objects:
  low: {size: [0.1, 0.1, 0.05], mass: 0.5, pose: {position: [0.45, 0.0, 0.025]}}
  top: {size: [0.06, 0.06, 0.06], mass: 0.3, pose: {position: [0.45, 0.0, 0.08]}}
fixtures:
  table: {kind: box, size: [0.40, 0.60, 0.02], pose: {position: [0.5, 0.0, -0.01]}}
steps:
  - {skill: pick, robot: panda, object: top}
""")
    assert set(task.objects) == {"low", "top"}  # validated: "top" rests on "low"
