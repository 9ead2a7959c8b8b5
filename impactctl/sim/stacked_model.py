"""One Pinocchio model holding every tracked arm, for one dynamics call per tick instead of one per arm.

The arms are independent kinematic chains on the universe (paper sec. VII-A: the stacked tracking QP of
eq. 23 is block diagonal), so the model made by appending each arm's model at the universe frame with the
identity placement has the arms' joints in stacking order and the same bodies: its RNEA, CRBA and
nonlinear effects are the per-arm ones stacked (M block diagonal, zeros between the arms). They are the same
bits: the joint placements come through unchanged (a product with the identity is exact), and the body
inertias — which ``pin.appendModel`` re-accumulates from the bodies a reduced model has merged, rounding
differently — are copied back from the arms' own models (``tests/sim/test_stacked_model.py`` compares the
calls bit for bit on random states).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import pinocchio as pin

from impactctl.errors import TrackingError

__all__ = ["StackedModel", "stack_models"]


@dataclass(frozen=True)
class StackedModel:
    """The joint model of several arms.

    Attributes:
        model: The Pinocchio model (universe + every arm's joints, in the order given).
        joint_offsets: Per arm, the index of its first joint in ``model`` minus 1 (arm joint i is
            ``model`` joint ``offset + i``; joint 0 is the universe).
    """

    model: pin.Model
    joint_offsets: tuple[int, ...]


def _prefixed(model: pin.Model, prefix: str) -> pin.Model:
    """A copy of ``model`` whose joint and frame names (the universe's aside) start with ``prefix`` (appended
    models must not repeat names)."""
    m = model.copy()
    for i in range(1, m.njoints):
        m.names[i] = prefix + m.names[i]
    for i in range(m.nframes):
        frame = m.frames[i]
        if frame.name != "universe":
            frame.name = prefix + frame.name
            m.frames[i] = frame
    return m


def stack_models(names: Sequence[str], models: Sequence[pin.Model]) -> StackedModel:
    """Append the arms' models (each a fixed-base chain whose velocity coordinates are its joints in order)
    into one model, the arms' inertias copied exactly (module doc).

    Raises:
        TrackingError: No model, or the joint model's velocity coordinates are not the arms' ones stacked.
    """
    if not models or len(names) != len(models):
        raise TrackingError(f"stack_models needs one name per model, got {len(names)} names, {len(models)} models",
                            constraint="arm")
    joint = models[0].copy()
    for name, m in zip(names[1:], models[1:], strict=True):
        joint = pin.appendModel(joint, _prefixed(m, f"{name}/"), 0, pin.SE3.Identity())
    offsets, offset, start = [], 0, 0
    for name, m in zip(names, models, strict=True):
        for i in range(1, m.njoints):
            j = offset + i
            if int(joint.joints[j].idx_v) != start + int(m.joints[i].idx_v):
                raise TrackingError(f"{name}: joint {m.names[i]!r} is not at its stacked velocity index in the "
                                    "joint model", constraint="arm", hint="each arm must be a fixed-base chain")
            joint.inertias[j] = m.inertias[i].copy()
        offsets.append(offset)
        offset += m.njoints - 1
        start += int(m.nv)
    if int(joint.nv) != start:
        raise TrackingError(f"the joint model has {joint.nv} velocity coordinates, the arms {start}",
                            constraint="arm")
    return StackedModel(joint, tuple(offsets))
