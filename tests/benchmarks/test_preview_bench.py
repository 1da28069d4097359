"""Static preview export speed and size (run by ``make bench``): a 5 s trial at 90 Hz on the
default subject's model (its 12 geometry objects animated), one line per figure, target beside it.
A reference (one Pinocchio forward pass per sample, the floor of any preview) is timed in the same
run, since the machine is loaded."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from tests.benchmarks.timing import best_time
from toolkit.arm.model import ArmModel
from toolkit.viz import scene


def _trial(model: ArmModel):
    t = np.arange(0.0, 5.0 + 1e-9, 1 / 90)
    s = t / t[-1]
    q = np.tile(model.neutral(), (t.size, 1))
    q[:, model.idx_q("shoulder_flexion")] = np.radians(10 + 75 * s)[:, None]
    q[:, model.idx_q("elbow_flexion")] = np.radians(90 - 80 * s)[:, None]
    q[:, model.idx_q("trunk_flexion")] = np.radians(15 * s)[:, None]
    return t, q


def test_static_preview_export_of_a_5_s_trial(tmp_path):
    model = ArmModel.from_subject()
    t, q = _trial(model)
    out = tmp_path / "preview.html"
    target = {"far": model.hand_position(q[-1])}
    export = lambda: scene.export_preview(model, (t, q), out, targets=target, aim_index=40, force=True)  # noqa: E731
    export()  # geometry loaded once
    seconds = best_time(export, 1, repeat=3)
    data = model.model.createData()
    ref = best_time(lambda: [pin.forwardKinematics(model.model, data, qk) for qk in q], 1, repeat=3)
    size = out.stat().st_size
    status = "ok" if seconds <= 1.0 else "MISSED"
    print(f"static preview export, 5 s trial ({t.size} samples, {model.visual_model.ngeoms} bodies): "
          f"{seconds:.3f} s (target <= 1 s) {status}; {size / 1e6:.2f} MB; "
          f"{seconds / ref:.0f}x one forward pass per sample ({ref * 1e3:.1f} ms)")
