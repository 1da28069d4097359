import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import yourdfpy

from tests.conftest import ROOT, require_shared
from toolkit.arm import anthropometry
from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import Prosthesis
from toolkit.arm.subject import DEFAULT_SUBJECT, Subject
from toolkit.arm.urdf import build_urdf, validate_urdf, write_urdf
from toolkit.errors import ModelError

RNG_SEED = 20240611


def test_build_is_deterministic():
    assert build_urdf(DEFAULT_SUBJECT) == build_urdf(Subject.from_height(1.75, sex="male", name="default"))
    assert build_urdf(DEFAULT_SUBJECT) != build_urdf(Subject.from_height(1.76, sex="male", name="default"))


def test_shipped_default_urdf_is_in_sync():
    shipped = (ROOT / "urdf" / "default_subject.urdf").read_text()
    assert shipped == build_urdf(DEFAULT_SUBJECT), "regenerate: synergy urdf -o urdf/default_subject.urdf --force"


def test_every_inertial_has_an_origin_and_de_leva_masses():
    s = Subject.from_height(1.8, sex="female", mass=61.0)
    text = build_urdf(s, Prosthesis(forearm_mass=0.9, hand_mass=0.45))
    inertials = re.findall(r"<inertial>(.*?)</inertial>", text, flags=re.S)
    assert inertials and all("<origin" in block for block in inertials)
    masses = dict(re.findall(r'<link name="(\w+)">\s*<inertial>.*?<mass value="([^"]+)"', text, flags=re.S))
    table = anthropometry.DE_LEVA["female"]
    assert float(masses["upper_arm"]) == pytest.approx(table["upper_arm"].mass * 61.0, rel=1e-12)
    assert float(masses["trunk"]) == pytest.approx(table["trunk"].mass * 61.0, rel=1e-12)
    assert float(masses["forearm"]) == pytest.approx(0.9)
    assert float(masses["prosthetic_hand"]) == pytest.approx(0.45)


def _fk_yourdfpy(path, names, q):
    robot = yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=False)
    out = []
    for qi in q:
        robot.update_cfg(dict(zip(names, qi, strict=True)))
        out.append(robot.get_transform("hand", "base")[:3, 3].copy())
    return np.array(out)


@pytest.mark.parametrize("side", ["right", "left"])
def test_pinocchio_and_yourdfpy_agree_on_forward_kinematics(tmp_path, side):
    subject = Subject.from_height(1.62, sex="female", side=side)
    model = ArmModel.from_subject(subject, Prosthesis(wrist=True))
    path = write_urdf(subject, tmp_path / "arm.urdf", prosthesis=Prosthesis(wrist=True))
    rng = np.random.default_rng(RNG_SEED)
    qs = np.array([model.random_q(rng) for _ in range(20)])
    pin_hand = np.array([model.hand_position(q) for q in qs])
    np.testing.assert_allclose(_fk_yourdfpy(path, model.joint_names, qs), pin_hand, atol=1e-12)


def test_left_side_mirrors_right():
    right = ArmModel.from_subject(Subject.from_height(1.7, side="right"))
    left = ArmModel.from_subject(Subject.from_height(1.7, side="left"))
    mirror = np.diag([1.0, 1.0, -1.0])
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(30):
        q = right.random_q(rng)
        for frame in ("shoulder", "elbow", "hand", "c7", "acromion"):
            np.testing.assert_allclose(left.frame_position(q, frame), mirror @ right.frame_position(q, frame),
                                       atol=1e-12)
        j_r, j_l = right.frame_jacobian(q, "hand", "world"), left.frame_jacobian(q, "hand", "world")
        np.testing.assert_allclose(j_l[:3], mirror @ j_r[:3], atol=1e-12)


def test_signs_of_the_joints_match_their_names():
    m = ArmModel.from_subject(DEFAULT_SUBJECT)
    i = {n: m.idx_q(n)[0] for n in m.joint_names}
    q0 = np.zeros(m.nq)
    q0[i["elbow_flexion"]] = m.lower[i["elbow_flexion"]]
    hand0 = m.position_in_reference(q0, "hand")
    assert hand0[1] < -0.6  # arm hangs straight down along -y_R

    def moved(joint, angle, frame="hand", ref=True):
        q = q0.copy()
        q[i[joint]] += angle
        return (m.position_in_reference(q, frame) if ref else m.frame_position(q, frame))

    assert moved("shoulder_flexion", 0.3)[0] > hand0[0] + 0.1  # forward
    assert moved("shoulder_abduction", 0.3)[2] > 0.1  # right arm goes out to +z (right)
    assert moved("elbow_flexion", 1.0)[0] > 0.2  # forearm swings forward
    s0 = m.frame_position(q0, "shoulder")
    assert moved("trunk_flexion", 0.3, "shoulder", ref=False)[0] > s0[0] + 0.1  # leans forward
    assert moved("trunk_lateral_bend", 0.2, "shoulder", ref=False)[2] > s0[2]  # towards prosthetic side
    assert moved("trunk_rotation", 0.3, "shoulder", ref=False)[0] > s0[0]  # prosthetic shoulder forward


def test_joint_limits_follow_the_prosthesis():
    p = Prosthesis(elbow_min=0.0, elbow_max=np.radians(145.0), elbow_velocity_limit=2.5, wrist=True)
    m = ArmModel.from_subject(DEFAULT_SUBJECT, p)
    e, w = m.idx_q("elbow_flexion")[0], m.idx_q("wrist_rotation")[0]
    assert (m.lower[e], m.upper[e], m.velocity_limit[e]) == pytest.approx((0.0, np.radians(145.0), 2.5))
    assert (m.lower[w], m.upper[w]) == pytest.approx((p.wrist_min, p.wrist_max))
    assert "wrist_rotation" not in ArmModel.from_subject(DEFAULT_SUBJECT).joint_names


def test_grasp_point_is_on_the_wrist_axis():
    m = ArmModel.from_subject(DEFAULT_SUBJECT, Prosthesis(wrist=True))
    rng = np.random.default_rng(RNG_SEED)
    q = m.random_q(rng)
    p0 = m.hand_position(q)
    q[m.idx_q("wrist_rotation")[0]] += 0.7
    np.testing.assert_allclose(m.hand_position(q), p0, atol=1e-14)


def test_shared_s1_subject_builds_a_model_with_its_lengths():
    s = Subject.from_vrproep(require_shared("data", "vrproep", "Raw", "S1", "userInfo.json"))
    m = ArmModel.from_subject(s)
    q = m.random_q(np.random.default_rng(RNG_SEED))
    shoulder, elbow, hand = (m.frame_position(q, f) for f in ("shoulder", "elbow", "hand"))
    assert np.linalg.norm(elbow - shoulder) == pytest.approx(0.2800000011920929, abs=1e-12)
    assert np.linalg.norm(hand - elbow) == pytest.approx(0.23000000417232514 + 0.16500000655651093 / 2, abs=1e-12)


GOOD = build_urdf(DEFAULT_SUBJECT)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda t: t.replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>', 1), "axis"),
        (lambda t: t.replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 2"/>', 1), "norm"),
        (lambda t: re.sub(r'<mass value="[^"]+"/>', '<mass value="-1.0"/>', t, count=1), "mass"),
        (lambda t: re.sub(r'izz="[^"]+"', 'izz="-0.5"', t, count=1), "positive definite"),
        (lambda t: re.sub(r'iyy="[^"]+"', 'iyy="100"', t, count=1), "triangle"),
        (lambda t: t.replace('<link name="elbow"/>', '<link name="elbow"/>\n  <link name="elbow"/>'), "duplicate link"),
        (lambda t: t.replace('<parent link="upper_arm"/>', '<parent link="humerus"/>', 1), "humerus"),
        (lambda t: re.sub(r'(<limit lower=")[^"]+(" upper=")([^"]+)', r"\g<1>2\g<2>1", t, count=1), "lower"),
        (lambda t: re.sub(r'velocity="[^"]+"', 'velocity="0"', t, count=1), "velocity"),
        (lambda t: re.sub(r'<inertial>\s*<origin[^>]*/>', "<inertial>", t, count=1), "origin"),
        (lambda t: t.replace('<link name="base"/>', '<link name="base"/>\n  <link name="floating"/>'), "root"),
        (lambda t: t.replace("</robot>", ""), "XML"),
        (lambda t: t.replace('<axis xyz="0 0 1"/>', '<axis xyz="0 nan 1"/>', 1), "axis"),
    ],
)
def test_validator_rejects_what_pinocchio_accepts(tmp_path, edit, match):
    bad = edit(GOOD)
    assert bad != GOOD
    with pytest.raises(ModelError, match=match):
        validate_urdf(bad)
    path = tmp_path / "bad.urdf"
    path.write_text(bad)
    with pytest.raises(ModelError, match=match):
        ArmModel.from_urdf(path)


def test_write_refuses_to_clobber(tmp_path):
    path = write_urdf(DEFAULT_SUBJECT, tmp_path / "a.urdf")
    from toolkit.errors import OutputExistsError

    with pytest.raises(OutputExistsError, match="--force"):
        write_urdf(DEFAULT_SUBJECT, path)
    write_urdf(Subject.from_height(1.6), path, force=True)
    assert path.read_text() == build_urdf(Subject.from_height(1.6))
    assert [p.name for p in tmp_path.iterdir()] == ["a.urdf"]  # no temporary left behind


def _chain(n: int) -> str:
    parts = ['<robot name="chain">'] + [f'<link name="l{i}"/>' for i in range(n + 1)]
    parts += [f'<joint name="j{i}" type="revolute"><parent link="l{i}"/><child link="l{i + 1}"/>'
              f'<axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>' for i in range(n)]
    return "".join(parts + ["</robot>"])


def test_validation_is_linear_in_the_number_of_joints():
    import time

    def best(text: str) -> float:
        times = []
        for _ in range(3):
            start = time.perf_counter()
            validate_urdf(text)
            times.append(time.perf_counter() - start)
        return min(times)

    # A ratio, not an absolute time: it holds on a loaded machine. The old walk to the root per link
    # was quadratic (ratio ~100); the 30,000-joint figure (target <= 2 s) is in tests/benchmarks.
    # Ten times the joints: about ten times the time (XML parsing and allocation of 10x the nodes cost
    # a little more than 10x on a loaded machine); quadratic would be ~100x.
    small, large = best(_chain(3_000)), best(_chain(30_000))
    assert large / small < 40


def test_a_long_cycle_beside_a_chain_is_found_in_linear_time():
    import time

    def ring(n: int) -> str:
        links = [f'<link name="r{i}"/>' for i in range(n)]
        links += [f'<joint name="k{i}" type="fixed"><parent link="r{i}"/><child link="r{(i + 1) % n}"/></joint>'
                  for i in range(n)]
        return "".join(links)

    def best(n: int) -> float:
        text = _chain(n).replace("</robot>", ring(n) + "</robot>")  # one root (l0), and a ring of links
        times = []
        for _ in range(3):
            start = time.perf_counter()
            with pytest.raises(ModelError, match="kinematic cycle through link 'r"):
                validate_urdf(text)
            times.append(time.perf_counter() - start)
        return min(times)

    # A ratio, as in the test above (an absolute 2 s bound failed on a loaded machine): ten times the
    # links, about ten times the time; a walk around the ring per link would be ~100x.
    assert best(15_000) / best(1_500) < 40
    with pytest.raises(ModelError, match="expected one root link, found none"):  # the ring alone: no root
        validate_urdf('<robot name="ring">' + ring(1_500) + "</robot>")


def test_urdf_text_of_a_wrong_type_is_a_model_error():
    with pytest.raises(ModelError, match="expected the URDF text"):
        validate_urdf(None)



@pytest.mark.parametrize("name", ['S"1', "O'Brien & <co>", "Jürgen"])
def test_subject_names_with_xml_characters_give_a_valid_urdf(name):
    # userInfo.json ids are free text: quotes, '&' or '<' must not break (or inject into) the XML.
    subject = Subject.from_height(1.7, name=name)
    text = build_urdf(subject)
    validate_urdf(text)
    assert ET.fromstring(text).get("name") == f"synergy_{name}_right"
    arm = ArmModel.from_subject(subject)
    assert arm.model.name == f"synergy_{name}_right"
    assert arm.nq == ArmModel.from_subject(DEFAULT_SUBJECT).nq
