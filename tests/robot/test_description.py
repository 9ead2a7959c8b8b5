"""Robot description files: built-ins load, bad files raise TaskFileError with FILE:LINE:COL and a clear message."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from impactctl.errors import RobotModelError, TaskFileError
from impactctl.robot.description import builtin_names, load_description, parse_description

ROBOTS = Path(__file__).resolve().parents[2] / "robots"


def test_builtins_load():
    assert {"panda", "dual_panda"} <= set(builtin_names())
    single = load_description("panda")
    assert single.arm_names == ["panda"]
    dual = load_description("dual_panda")
    assert dual.arm_names == ["left", "right"]
    assert dual.arm_arm_collision
    assert dual.arms["left"].limits.torque == [87, 87, 87, 87, 12, 12, 12]
    assert dual.arms["right"].limits.ee_linear_velocity == 1.7


def test_path_relative_to_base_dir(tmp_path):
    (tmp_path / "cells").mkdir()
    (tmp_path / "cells" / "mine.yaml").write_text((ROBOTS / "panda.yaml").read_text())
    desc = load_description("cells/mine.yaml", base_dir=tmp_path)
    assert desc.source == (tmp_path / "cells" / "mine.yaml").resolve()
    with pytest.raises(RobotModelError, match="does not exist"):
        load_description("cells/missing.yaml", base_dir=tmp_path)
    with pytest.raises(RobotModelError, match="built-in cells: dual_panda, panda"):
        load_description("no_such_cell")


def test_description_does_not_import_pinocchio():
    code = ("import sys; from impactctl.robot.description import load_description; "
            "load_description('dual_panda'); print('pinocchio' in sys.modules, 'casadi' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False False"


def _mutated(edit) -> str:
    data = yaml.safe_load((ROBOTS / "panda.yaml").read_text())
    edit(data["arms"]["panda"])
    return yaml.safe_dump(data, sort_keys=False)


def _error(text: str) -> TaskFileError:
    with pytest.raises(TaskFileError) as info:
        parse_description(text, "cell.yaml")
    return info.value


def test_unknown_key_is_located():
    text = (ROBOTS / "panda.yaml").read_text().replace("    tool_frame: panda_hand_tcp",
                                                       "    tool_frame: panda_hand_tcp\n    colour: red")
    err = _error(text)
    line = next(i for i, row in enumerate(text.splitlines(), 1) if "colour" in row)
    assert str(err.errors[0]) == f"cell.yaml:{line}:5: arms.panda.colour: unknown key 'colour'"


def test_non_finite_limit():
    err = _error(_mutated(lambda a: a["limits"]["velocity"].__setitem__(2, float("nan"))))
    assert err.errors[0].path == "arms.panda.limits.velocity[2]"
    assert "not a finite number" in err.errors[0].message
    err = _error(_mutated(lambda a: a["limits"].__setitem__("ee_linear_velocity", float("inf"))))
    assert err.errors[0].path == "arms.panda.limits.ee_linear_velocity"


def test_negative_limit():
    err = _error(_mutated(lambda a: a["limits"]["acceleration"].__setitem__(1, -7.5)))
    assert "acceleration[1] = -7.5 must be > 0" in str(err)
    assert err.errors[0].path.startswith("arms.panda.limits.acceleration")
    err = _error(_mutated(lambda a: a["limits"].__setitem__("ee_angular_velocity", 0.0)))
    assert "greater than 0" in str(err)


def test_wrong_length():
    err = _error(_mutated(lambda a: a["limits"]["jerk"].pop()))
    assert "limits.jerk has 6 entries but home has 7" in str(err)
    err = _error(_mutated(lambda a: (a["home"].pop(), [a["limits"][k].pop() for k in
                                                       ("velocity", "acceleration", "jerk", "torque")])))
    assert "home has 6 entries, the URDF has 7 unlocked joints" in str(err)
    assert err.errors[0].path == "arms.panda.home"


def test_home_outside_urdf_limits_and_bad_references():
    err = _error(_mutated(lambda a: a["home"].__setitem__(3, 0.5)))
    assert "home[3] = 0.5 is outside the URDF limits of panda_joint4" in str(err)
    err = _error(_mutated(lambda a: a.__setitem__("tool_frame", "panda_nose")))
    assert "no frame 'panda_nose'" in str(err)
    err = _error(_mutated(lambda a: a.__setitem__("urdf", "panda_description/urdf/nope.urdf")))
    assert err.errors[0].path == "arms.panda.urdf"
    err = _error(_mutated(lambda a: a.__setitem__("locked_joints", {})))  # 9 joints vs 7 home values
    assert "the URDF has 9 unlocked joints" in str(err)


def test_invalid_yaml_and_non_mapping():
    err = _error("name: [unclosed\n")
    assert "invalid YAML" in str(err)
    err = _error("- 1\n- 2\n")
    assert "must be a YAML mapping" in str(err)
