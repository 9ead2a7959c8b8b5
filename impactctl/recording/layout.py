"""A Foxglove layout for the log: a 3D panel, joint velocities against their limits, the events.

The document is what Foxglove's "Import layout" reads (``configById``, ``layout`` as a mosaic tree of panel
ids, ``globalVariables``, ``userNodes``, ``playbackConfig``). Panels:

* ``3D``: display frame ``world``, the URDF on ``/robot_description`` (hidden by default in Foxglove, turned
  on here), ``/objects``, ``/fixtures`` and ``/scene``; ``/robot_model`` (the same meshes as SceneUpdate
  models) is left off, as it would draw the arms twice;
* one ``Tab`` per arm with, per joint, a ``Plot`` of the measured and planned velocity against ±limit
  (``/<arm>/joint_limits``), and the tool speed against its limit;
* ``RosOut`` (the Log panel) on ``/events``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from impactctl.robot.cell import Cell

_VELOCITY_COLORS = ("#4e98e2", "#f5774d", "#a0a0a0", "#a0a0a0")


def _plot(title: str, series: list[tuple[str, str, str]]) -> dict[str, Any]:
    """A Plot panel config: ``series`` of (message path, label, colour) against the log time."""
    return {"foxglovePanelTitle": title,
            "paths": [{"value": path, "enabled": True, "timestampMethod": "receiveTime", "label": label,
                       "color": color} for path, label, color in series],
            "showXAxisLabels": True, "showYAxisLabels": True, "showLegend": True, "legendDisplay": "floating",
            "showPlotValuesInLegend": False, "isSynced": True, "xAxisVal": "timestamp", "sidebarDimension": 240}


def _mosaic(ids: list[str], direction: str = "column") -> Any:
    """A balanced mosaic tree over panel ``ids`` (alternating split directions)."""
    if len(ids) == 1:
        return ids[0]
    half = (len(ids) + 1) // 2
    other = "row" if direction == "column" else "column"
    return {"direction": direction, "first": _mosaic(ids[:half], other), "second": _mosaic(ids[half:], other),
            "splitPercentage": 100.0 * half / len(ids)}


def arm_plots(arm: str, joint_names: list[str]) -> dict[str, dict[str, Any]]:
    """Plot panel configs of one arm by panel id: one per joint velocity, one for the tool speed."""
    panels = {}
    for i, joint in enumerate(joint_names):
        series = [(f"/{arm}/joint_states.velocity[{i}]", "measured", _VELOCITY_COLORS[0]),
                  (f"/{arm}/joint_reference.velocity[{i}]", "planned", _VELOCITY_COLORS[1]),
                  (f"/{arm}/joint_limits.velocity_max[{i}]", "+limit", _VELOCITY_COLORS[2]),
                  (f"/{arm}/joint_limits.velocity_min[{i}]", "-limit", _VELOCITY_COLORS[3])]
        panels[f"Plot!{arm}_qd{i + 1}"] = _plot(f"{arm} {joint} velocity [rad/s]", series)
    panels[f"Plot!{arm}_tool"] = _plot(f"{arm} tool speed [m/s]", [
        (f"/{arm}/tool.speed", "measured", _VELOCITY_COLORS[0]),
        (f"/{arm}/tool.reference_speed", "planned", _VELOCITY_COLORS[1]),
        (f"/{arm}/tool.speed_limit", "limit", _VELOCITY_COLORS[2])])
    return panels


def three_d_panel() -> dict[str, Any]:
    """The 3D panel config: world frame, URDF and scene topics on, the SceneUpdate robot model off."""
    visible = {"visible": True}
    return {"followTf": "world", "followMode": "follow-pose",
            "cameraState": {"distance": 3.0, "perspective": True, "phi": 55.0, "thetaOffset": 60.0,
                            "targetOffset": [0.4, 0.0, 0.2], "target": [0, 0, 0], "targetOrientation": [0, 0, 0, 1],
                            "fovy": 45.0, "near": 0.01, "far": 500.0},
            "scene": {"transforms": {"showLabel": False, "axisScale": 0.5}},
            "transforms": {},
            "topics": {"/robot_description": visible, "/objects": visible, "/fixtures": visible, "/scene": visible,
                       "/robot_model": {"visible": False}},
            "layers": {"grid": {"visible": True, "layerId": "foxglove.Grid", "frameId": "world", "size": 4,
                                "divisions": 40, "lineWidth": 1, "color": "#248eff40", "position": [0, 0, 0],
                                "rotation": [0, 0, 0], "order": 1}},
            "publish": {"type": "point", "poseTopic": "/move_base_simple/goal", "pointTopic": "/clicked_point",
                        "poseEstimateTopic": "/initialpose", "poseEstimateXDeviation": 0.5,
                        "poseEstimateYDeviation": 0.5, "poseEstimateThetaDeviation": 0.26179939},
            "imageMode": {}}


def foxglove_layout(cell: Cell) -> dict[str, Any]:
    """The layout for a log of ``cell`` (an :class:`impactctl.robot.Cell`: its arms and joint names)."""
    config: dict[str, Any] = {"3D!impactctl": three_d_panel(),
                              "RosOut!impactctl": {"searchTerms": [], "minLogLevel": 1, "topicToRender": "/events"}}
    tabs = []
    for arm_name, arm in cell.arms.items():
        plots = arm_plots(arm_name, list(arm.joint_names))
        config.update(plots)
        tabs.append({"title": arm_name, "layout": _mosaic(list(plots))})
    config["Tab!impactctl"] = {"activeTabIdx": 0, "tabs": tabs}
    layout = {"direction": "row",
              "first": {"direction": "column", "first": "3D!impactctl", "second": "RosOut!impactctl",
                        "splitPercentage": 75},
              "second": "Tab!impactctl", "splitPercentage": 50}
    return {"configById": config, "globalVariables": {}, "userNodes": {}, "playbackConfig": {"speed": 1.0},
            "layout": layout}
