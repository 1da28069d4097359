"""Preview a subject's arm model: an able-bodied reach to the Far target, simulated on the model
(the nominal calibrated AB user of the shipped population model) and written as one offline HTML
file (open it in any browser; add ``#t=1.0`` to the URL to pause at t = 1 s).

    .venv/bin/python examples/preview_model.py [HEIGHT_M] [OUT.html]

The same from the command line: ``synergy preview --from-height 1.75 --simulate far --modality ab
-o out/preview.html``.
"""

import sys
from pathlib import Path

import numpy as np

from planners.experiment import simulate_reach
from planners.targets import target_position
from toolkit.arm.subject import Subject
from toolkit.viz import export_preview

height = float(sys.argv[1]) if len(sys.argv) > 1 else 1.75
out = Path(sys.argv[2]) if len(sys.argv) > 2 else Path("out/preview_model.html")

subject = Subject.from_height(height)
model, motion = simulate_reach(subject, "ab", "far")  # the AB reach is planned on the human elbow
print(model.summary())

far = target_position(subject, "far")
miss_mm = np.linalg.norm(model.hand_position(motion.q[-1]) - far) * 1000
print(f"\n{len(motion.t)} samples at 90 Hz ({motion.t[-1]:.2f} s); hand ends {miss_mm:.1f} mm from the target")

# The planner's Motion carries its target; forearm and hand are drawn in the human colour (AB).
path = export_preview(model, motion, out, force=True)
print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)")
