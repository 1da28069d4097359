"""General task-space synergy in 3-D: a simulated Far reach at 90 Hz on the toolkit's arm, the
shoulder flexing while the arm rolls about the reach line (an out-of-plane motion the planar
formula does not model), integrated open loop and closed loop; then the same synergy on
example-robot-data's human, and its C code.

Run: .venv/bin/python examples/general_synergy_3d.py
"""

import tempfile

import numpy as np

from toolkit.arm.human_description import human_description_arm
from toolkit.arm.model import ArmModel
from toolkit.synergy.codegen import generate_c
from toolkit.synergy.general import GeneralSynergy

FS, T, FLEX, ROLL = 90.0, 1.5, 0.7, 0.25  # Hz, s, rad, rad


def min_jerk(t):
    s = min(max(t / T, 0.0), 1.0)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def rot(axis, angle):
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def shoulder_angles(R):  # toolkit shoulder: R = Ry(rotation) Rx(-abduction) Rz(flexion)
    return np.array([np.arctan2(R[0, 2], R[2, 2]), np.arcsin(R[1, 2]), np.arctan2(R[1, 0], R[1, 1])])


arm = ArmModel.from_subject()
print(arm.summary().splitlines()[1])
SH, ELBOW = arm.idx_q("shoulder"), arm.idx_q("prosthesis")[0]  # (the girdle stays at zero here)
for gain in (0.0, 50.0):
    syn = GeneralSynergy(arm, gain=gain, dt=1 / FS)
    q = arm.neutral()
    q[ELBOW] = np.pi / 2  # Start posture: upper arm down, elbow at 90 deg
    d = syn.engage(q)

    def shoulder(t, d=d):
        s = min_jerk(t)
        return shoulder_angles(rot(d, ROLL * s) @ rot(np.array([0.0, 0.0, 1.0]), FLEX * s))

    worst, limited = 0.0, 0
    for k in range(int(T * FS) + 1):
        t = k / FS
        q[SH] = shoulder(t)
        qd_u = np.r_[0.0, 0.0, 0.0, (shoulder(t + 1e-6) - shoulder(t - 1e-6)) / 2e-6]
        worst = max(worst, np.linalg.norm(syn.perpendicular_error(q)))
        step = syn.step(q, qd_u)
        limited += step.at_limit
        q[ELBOW] += step.qd_p[0] / FS
    reach = (syn.hand_in_reference(q) - syn.p0) @ d
    print(f"{'closed' if gain else 'open'} loop (gain {gain:g}/s): hand moved {reach * 1e3:.0f} mm along the line, "
          f"max perpendicular deviation {worst * 1e3:.3f} mm, {limited} limited steps")

human = human_description_arm()  # left arm; trunk, shoulder and elbow groups, {R} = left clavicle
syn = GeneralSynergy(human, origin_frame="left_shoulder_Z")
q = np.zeros(human.nq)
q[human.idx_q(["left_shoulder_X", "left_elbow_Z"])] = [0.4, 1.2]
d = syn.engage(q)
# shoulder turning about the S-E-H plane normal (0.5 rad/s), through the three shoulder joints
p_s = human.position_in_reference(q, "left_shoulder_Z")
normal = np.cross(human.position_in_reference(q, "elbow") - p_s, d)
sh = human.idx_q("shoulder")
qd_sh = np.linalg.solve(human.frame_jacobian(q, "elbow", reference="shoulder")[3:, sh],
                        0.5 * normal / np.linalg.norm(normal))
for label, qd_u in (("in-plane shoulder motion", np.r_[np.zeros(5), qd_sh]),
                    ("3-D shoulder motion", np.r_[np.zeros(5), 0.3, -0.2, 0.5])):
    step = syn.step(q, qd_u)
    print(f"human_description left arm, {label}: elbow {step.qd_p[0]:+.4f} rad/s, perpendicular hand "
          f"velocity left {np.linalg.norm(step.v_perp) * 1e3:.3f} mm/s (the least achievable with one elbow)")

with tempfile.TemporaryDirectory() as out:
    paths = generate_c(arm, out, gain=50.0)
    print("C step:", ", ".join(f"{p.name} ({p.stat().st_size} bytes)" for p in paths))
