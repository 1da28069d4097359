import json
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from tests.conftest import require_shared
from toolkit import anthropometry
from toolkit.errors import LogFormatError, ProsthesisError, SubjectError
from toolkit.prosthesis import Prosthesis
from toolkit.subject import DEFAULT_SUBJECT, Subject


# Below 0.52 m the female hand (0.098 h) is shorter than the 0.05 m segment minimum.
@given(st.floats(0.52, 2.5), st.sampled_from(["male", "female"]))
def test_from_height_uses_de_leva_ratios(height, sex):
    s = Subject.from_height(height, sex=sex)
    ratios = anthropometry.DE_LEVA[sex]
    assert s.upper_arm_length == pytest.approx(ratios["upper_arm"].length * height, rel=1e-15)
    assert s.forearm_length == pytest.approx(ratios["forearm"].length * height, rel=1e-15)
    assert s.hand_length == pytest.approx(ratios["hand"].length * height, rel=1e-15)


def test_de_leva_lengths_are_the_method_values():
    # method.md section 7: 0.1618 / 0.1545 / 0.1079 h (male), 0.1586 / 0.1523 / 0.0980 h (female)
    m = Subject.from_height(1.0, sex="male")
    f = Subject.from_height(1.0, sex="female")
    assert (m.upper_arm_length, m.forearm_length, m.hand_length) == pytest.approx((0.1618, 0.1545, 0.1079))
    assert (f.upper_arm_length, f.forearm_length, f.hand_length) == pytest.approx((0.1586, 0.1523, 0.0980))


def test_grasp_point_is_forearm_plus_half_hand():
    s = Subject(1.7, 0.3, 0.25, 0.18)
    assert s.l_u == 0.3
    assert s.l_l == pytest.approx(0.25 + 0.09)


def test_shared_s1_userinfo_gives_its_lengths():
    path = require_shared("data", "vrproep", "Raw", "S1", "userInfo.json")
    info = json.loads(path.read_text())
    s = Subject.from_vrproep(path)
    assert s.height == info["height"]
    assert s.upper_arm_length == info["upperArmLength"]
    assert s.forearm_length == info["forearmLength"]
    assert s.hand_length == info["handLength"]
    assert s.side == "right" and s.name == "S1"


def test_lefty_means_left_prosthetic_side(tmp_path):
    p = tmp_path / "userInfo.json"
    p.write_text(json.dumps({**DEFAULT_SUBJECT.to_vrproep(), "lefty": True}))
    assert Subject.from_vrproep(p).side == "left"


@pytest.mark.parametrize(
    ("field", "value"),
    [("height", 0.3), ("height", 3.0), ("height", float("nan")), ("height", float("inf")),
     ("upper_arm_length", 0.0), ("upper_arm_length", -0.3), ("upper_arm_length", 0.81),
     ("forearm_length", 0.04), ("hand_length", float("nan")), ("hand_length", "long"),
     ("side", "middle"), ("sex", "other"), ("mass", -70.0), ("name", "")],
)
def test_bad_subject_value_names_the_field(field, value):
    kwargs = dict(height=1.7, upper_arm_length=0.3, forearm_length=0.25, hand_length=0.18)
    kwargs[field] = value
    with pytest.raises(SubjectError, match=field):
        Subject(**kwargs)


def test_range_is_in_the_message():
    with pytest.raises(SubjectError, match=r"\[0.05, 0.8\]"):
        Subject(1.7, 0.9, 0.25, 0.18)


@pytest.mark.parametrize(
    ("content", "match"),
    [("{not json", "not valid JSON"), ("[1, 2]", "JSON object"),
     (json.dumps({"height": 1.7, "upperArmLength": 0.3, "forearmLength": 0.25, "lefty": False}), "handLength"),
     (json.dumps({"height": 1.7, "upperArmLength": 0.3, "forearmLength": 0.25, "handLength": 0.2}), "lefty"),
     (json.dumps({"height": 1.7, "upperArmLength": 0.3, "forearmLength": 0.25, "handLength": 0.2,
                  "lefty": "yes"}), "lefty")],
)
def test_malformed_userinfo_names_file_and_field(tmp_path, content, match):
    p = tmp_path / "userInfo.json"
    p.write_text(content)
    with pytest.raises(LogFormatError, match=match) as err:
        Subject.from_vrproep(p)
    assert str(p) in str(err.value)


def test_implausible_userinfo_value_names_file_and_field(tmp_path):
    p = tmp_path / "userInfo.json"
    p.write_text(json.dumps({**DEFAULT_SUBJECT.to_vrproep(), "upperArmLength": 2.8}))
    with pytest.raises(SubjectError, match="upper_arm_length") as err:
        Subject.from_vrproep(p)
    assert str(p) in str(err.value)


def test_missing_userinfo_file(tmp_path):
    with pytest.raises(LogFormatError, match="not found"):
        Subject.from_vrproep(tmp_path / "nope.json")


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [(dict(elbow_min=math.radians(150)), "elbow_min"), (dict(elbow_max=-0.1), "elbow_max"),
     (dict(elbow_velocity_limit=0.0), "elbow_velocity_limit"), (dict(wrist_min=1.0, wrist_max=0.5), "wrist_min"),
     (dict(forearm_mass=-1.0), "forearm_mass"), (dict(elbow_max=float("nan")), "elbow_max")],
)
def test_bad_prosthesis_names_the_field(kwargs, field):
    with pytest.raises(ProsthesisError, match=field):
        Prosthesis(**kwargs)


def test_vrproep_roundtrip(tmp_path):
    p = tmp_path / "userInfo.json"
    for s in (Subject(1.65, 0.28, 0.23, 0.165, side="left", name="S9"),
              Subject.from_height(1.8, sex="female", name="sim", mass=64.0)):
        p.write_text(json.dumps(s.to_vrproep()))
        assert Subject.from_vrproep(p) == s


def test_from_height_rejects_segments_outside_range():
    with pytest.raises(SubjectError, match="hand_length"):
        Subject.from_height(0.5, sex="female")
