"""The kinematics of one frame relative to another on a Pinocchio model of only the joints
between them, rooted at the base frame: one short ``computeFrameJacobian`` per sample, already in
base axes, on data of its own (:meth:`ArmModel.relative_pass <toolkit.arm.model.ArmModel.relative_pass>`;
the general synergy's per-sample kinematics in {R}).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from toolkit.errors import ModelError


class RelativePass(NamedTuple):
    """What :meth:`ArmModel.relative_pass` returns: ``idx``, the q indices (and Jacobian columns) of
    the joints between the two frames; ``columns``, what to index ``q`` with for ``run``: the same
    as a slice when they are contiguous (``q[columns]`` is cheaper than ``q[idx]``), else ``idx``;
    ``run(q_chain)``, the Jacobian
    (6, len(idx)) relative to the base in base axes, a new array; ``position`` (3,) and
    ``rotation`` (3, 3), the frame in base coordinates at the last ``run`` (read-only views into
    the pass's own data)."""

    idx: np.ndarray
    columns: slice | np.ndarray
    run: Callable[[np.ndarray], np.ndarray]
    position: np.ndarray
    rotation: np.ndarray


def relative_pass(model: pin.Model, fid: int, bid: int) -> RelativePass:
    """The :class:`RelativePass` of frame ``fid`` relative to frame ``bid`` of ``model`` (Pinocchio
    frame ids); ``ModelError`` if ``bid`` is not on ``fid``'s chain."""
    chain = set(model.supports[model.frames[fid].parentJoint])
    below = set(model.supports[model.frames[bid].parentJoint])
    if not below <= chain:
        raise ModelError(f"frame {model.frames[bid].name!r} is not on the kinematic chain of frame "
                         f"{model.frames[fid].name!r}")
    keep = sorted(chain - below)
    lock = [j for j in range(1, model.njoints) if j not in keep]
    # Joints that move both frames (below the base) or neither are locked at neutral: they
    # cannot change the relative placement. The reduced model's root is then moved to the base
    # frame, so its "world" is the base frame and its Jacobians need no rotation afterwards.
    red = pin.buildReducedModel(model, lock, pin.neutral(model)) if lock else model.copy()
    scratch = red.createData()
    pin.framesForwardKinematics(red, scratch, pin.neutral(red))
    f_red = red.getFrameId(model.frames[fid].name, model.frames[fid].type)
    b_red = red.getFrameId(model.frames[bid].name, model.frames[bid].type)
    to_base = scratch.oMf[b_red].inverse()
    for j in range(1, red.njoints):
        if red.parents[j] == 0:
            red.jointPlacements[j] = to_base * red.jointPlacements[j]
    for k in range(len(red.frames)):
        if red.frames[k].parentJoint == 0:
            fr = red.frames[k]
            fr.placement = to_base * fr.placement
            red.frames[k] = fr
    data = red.createData()
    idx = np.array([model.joints[j].idx_q for j in keep], dtype=int)
    jac, lwa = pin.computeFrameJacobian, pin.LOCAL_WORLD_ALIGNED

    def run(q_chain: np.ndarray) -> np.ndarray:
        return jac(red, data, q_chain, f_red, lwa)
    contiguous = len(idx) > 0 and bool(np.all(np.diff(idx) == 1))
    position, rotation = data.oMf[f_red].translation.view(), data.oMf[f_red].rotation.view()
    position.flags.writeable = rotation.flags.writeable = False
    return RelativePass(idx, slice(int(idx[0]), int(idx[-1]) + 1) if contiguous else idx, run, position, rotation)
