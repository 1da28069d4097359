"""Far reach of the default subject: able-bodied, the three simulated prosthesis users, and the
optimal task-space-synergy reach; prints hand error and trunk (C7) travel of each.

Run: .venv/bin/python examples/simulate_far_reach.py
"""

import numpy as np

from planners.ep_user import ep_reach
from planners.js_user import js_reach
from planners.optimal import optimal_reach, resimulate
from planners.reach import able_bodied_reach, geometry
from planners.targets import target_position
from planners.ts_user import ts_reach
from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import HUMAN_ELBOW, PAPER_ELBOW
from toolkit.arm.subject import DEFAULT_SUBJECT
from toolkit.synergy import interfaces

subject = DEFAULT_SUBJECT
target = target_position(subject, "far")
arm_ab = ArmModel.from_subject(subject, HUMAN_ELBOW)
arm = ArmModel.from_subject(subject, PAPER_ELBOW)
rng = np.random.default_rng(0)


def report(name, model, motion):
    p = model.placements(motion.q, ("hand", "c7"))
    err = np.linalg.norm(p["hand"][0][-1] - target)
    c7 = np.linalg.norm(p["c7"][0][-1] - p["c7"][0][0])
    print(f"{name:<12} {motion.t[-1]:5.2f} s   hand error {err * 1e3:5.1f} mm   C7 travel {c7 * 1e3:6.1f} mm")


print(
    f"subject {subject.name}: h = {subject.height} m, target Far at {np.round(target, 3)} m (standing frame)"
)
shoulder = arm.frame_position(arm.neutral(), "shoulder")
print(f"arm reach {geometry(arm).reach:.3f} m; target {np.linalg.norm(target - shoulder):.3f} m from the shoulder")
report("AB", arm_ab, able_bodied_reach(arm_ab, target, "far", rng))
heuristic = ts_reach(arm, interfaces.TaskSpaceSynergy(subject, PAPER_ELBOW, 1 / 90), target, "far", rng)
report("TS user", arm, heuristic)
report(
    "JS user",
    arm,
    js_reach(arm, interfaces.JointSpaceSynergy(subject, PAPER_ELBOW, 1 / 90), target, "far", rng),
)
report(
    "EP user",
    arm,
    ep_reach(arm, interfaces.EMGProportional(subject, PAPER_ELBOW, 1 / 90), target, "far", rng),
)
# 15 intervals of 0.13 s: the default 30 give the same C7 travel (to 0.1 mm) and hand error in twice the time.
opt = optimal_reach(arm, target, init=heuristic, n=15)
report("TS optimal", arm, resimulate(arm, opt, subject, PAPER_ELBOW))
