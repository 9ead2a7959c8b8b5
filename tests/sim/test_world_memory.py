"""What a headless world leaves out of PyBullet's client (impactctl.sim.world, module doc: memory)."""

from __future__ import annotations

from typing import Any

from simkit import task_text

from impactctl.sim import world as sim_world
from impactctl.taskfile import parse_taskfile


class _Plugins:
    """Records the plugin calls of a PyBullet module stand-in."""

    def __init__(self, loaded_id: int) -> None:
        self.loaded_id, self.calls = loaded_id, []

    def loadPlugin(self, name: str, physicsClientId: int) -> int:  # noqa: N802 (PyBullet's name)
        self.calls.append(("load", name, physicsClientId))
        return self.loaded_id

    def unloadPlugin(self, plugin: int, physicsClientId: int) -> None:  # noqa: N802
        self.calls.append(("unload", plugin, physicsClientId))


def test_the_renderer_plugin_is_unloaded_by_its_id():
    p = _Plugins(loaded_id=2)
    sim_world._drop_renderer(p, 7)
    assert p.calls == [("load", sim_world.RENDERER_PLUGIN, 7), ("unload", 2, 7)]


def test_no_renderer_plugin_nothing_is_unloaded():
    p = _Plugins(loaded_id=-1)
    sim_world._drop_renderer(p, 7)
    assert p.calls == [("load", sim_world.RENDERER_PLUGIN, 7)]


def test_a_headless_world_drops_the_renderer(panda_cell, monkeypatch):
    seen: dict[str, Any] = {}
    monkeypatch.setattr(sim_world, "_drop_renderer", lambda p, c: seen.setdefault("dropped", c))
    with sim_world.build_world(parse_taskfile(task_text("panda")), panda_cell) as world:
        assert seen["dropped"] == world.client
        assert len(world.arms) == 1
