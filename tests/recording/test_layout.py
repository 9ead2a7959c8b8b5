"""`impactctl layout`: a Foxglove layout with a 3D panel, velocity-vs-limit plots per arm and the events."""

from __future__ import annotations

import json

from impactctl.cli.app import main


def _panels(layout) -> list[str]:
    """Panel ids in the mosaic tree, tabs included."""
    def walk(node):
        if isinstance(node, str):
            return [node] + [p for tab in layout["configById"].get(node, {}).get("tabs", [])
                             for p in walk(tab["layout"])]
        return walk(node["first"]) + walk(node["second"])
    return walk(layout["layout"])


def test_layout_command_prints_a_complete_layout(capsys):
    assert main(["layout", "--robot", "panda"]) == 0
    layout = json.loads(capsys.readouterr().out)
    panels = _panels(layout)
    assert set(panels) == set(layout["configById"])  # every panel is placed, every placed panel configured
    assert {p.split("!")[0] for p in panels} == {"3D", "RosOut", "Tab", "Plot"}
    assert layout["configById"]["RosOut!impactctl"]["topicToRender"] == "/events"
    three_d = layout["configById"]["3D!impactctl"]
    assert three_d["followTf"] == "world" and three_d["topics"]["/robot_description"] == {"visible": True}
    joint3 = layout["configById"]["Plot!panda_qd3"]
    assert [p["value"] for p in joint3["paths"]] == ["/panda/joint_states.velocity[2]",
                                                      "/panda/joint_reference.velocity[2]",
                                                      "/panda/joint_limits.velocity_max[2]",
                                                      "/panda/joint_limits.velocity_min[2]"]
    assert "[rad/s]" in joint3["foxglovePanelTitle"]


def test_layout_has_one_tab_per_arm(capsys):
    assert main(["layout"]) == 0
    tabs = json.loads(capsys.readouterr().out)["configById"]["Tab!impactctl"]["tabs"]
    assert [t["title"] for t in tabs] == ["left", "right"]
