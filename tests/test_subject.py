import dataclasses
import json
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from tests.conftest import require_shared
from toolkit.arm import anthropometry
from toolkit.arm.prosthesis import Prosthesis
from toolkit.arm.subject import DEFAULT_SUBJECT, Subject
from toolkit.errors import LogFormatError, ProsthesisError, SubjectError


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


# --- VRProEP type, weight and the arm of each modality -------------------------------------------

S16_INFO = {"name": "S", "familyName": "16", "id": "S16", "weight": 55.0, "height": 1.67, "upperArmLength": 0.26,
            "forearmLength": 0.23, "handLength": 0.17, "type": 0, "lefty": True}
"""The fields of the published S16 userInfo.json (case study, left prosthetic side)."""


def _write_info(tmp_path, info, subject="S16"):
    p = tmp_path / "Raw" / subject / "userInfo.json"
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(info))
    return p


def test_case_study_userinfo_gives_type_weight_and_the_arm_of_each_modality(tmp_path):
    s = Subject.from_vrproep(_write_info(tmp_path, S16_INFO))
    assert (s.side, s.subject_type, s.is_case_study, s.mass, s.body_mass) == ("left", 0, True, 55.0, 55.0)
    assert {m: s.trial_side(m) for m in ("AB", "EP", "TS", "JS")} == {
        "AB": "right", "EP": "left", "TS": "left", "JS": "left"}
    able = Subject.from_vrproep(_write_info(tmp_path, {**S16_INFO, "type": 2}, "S17"))
    assert not able.is_case_study and {able.trial_side(m) for m in ("AB", "TS")} == {"left"}
    right = dataclasses.replace(s, side="right")
    assert right.trial_side("AB") == "left" and right.trial_side("EP") == "right"
    with pytest.raises(SubjectError, match="modality"):
        s.trial_side("XX")


def test_the_folder_names_the_subject_when_userinfo_carries_another_id(tmp_path):
    assert Subject.from_vrproep(_write_info(tmp_path, {**S16_INFO, "id": "S5"}, "S6")).name == "S6"


def test_type_and_weight_round_trip_through_userinfo(tmp_path):
    s = Subject(1.67, 0.26, 0.23, 0.17, side="left", name="S16", mass=55.0, subject_type=0)
    p = _write_info(tmp_path, s.to_vrproep())
    assert Subject.from_vrproep(p) == s
    assert json.loads(p.read_text())["weight"] == 55.0


@pytest.mark.parametrize(
    ("field", "value"),
    [("height", "1.67"), ("upperArmLength", None), ("forearmLength", True), ("handLength", [0.17]),
     ("lefty", "true"), ("lefty", 1), ("type", "0"), ("type", 0.5), ("type", False), ("weight", "55"),
     ("weight", {"kg": 55}), ("id", ["S16"])],
)
def test_userinfo_field_of_the_wrong_json_type_names_file_field_and_value(tmp_path, field, value):
    p = _write_info(tmp_path, {**S16_INFO, field: value})
    with pytest.raises(LogFormatError, match=field) as err:
        Subject.from_vrproep(p)
    assert str(p) in str(err.value) and repr(value) in str(err.value)


def test_weight_and_mass_that_disagree_are_refused(tmp_path):
    with pytest.raises(LogFormatError, match="weight.*mass"):
        Subject.from_vrproep(_write_info(tmp_path, {**S16_INFO, "mass": 60.0}))


@pytest.mark.parametrize("weight", [0.0, -55.0, 5000.0, float("nan")])
def test_implausible_weight_is_a_subject_error_naming_mass(tmp_path, weight):
    p = tmp_path / "userInfo.json"
    p.write_text(json.dumps({**S16_INFO, "weight": weight}))
    with pytest.raises((SubjectError, LogFormatError), match="mass|weight"):
        Subject.from_vrproep(p)


@pytest.mark.parametrize("path", [None, "", 3.0, ["userInfo.json"]])
def test_userinfo_path_that_is_not_a_path_is_a_clear_error(path):
    with pytest.raises(LogFormatError, match="userInfo"):
        Subject.from_vrproep(path)


def test_userinfo_path_that_is_a_directory_is_a_clear_error(tmp_path):
    with pytest.raises(LogFormatError, match="directory"):
        Subject.from_vrproep(tmp_path)


@pytest.mark.parametrize(
    ("height", "lengths"),
    [(1.0, (0.8, 0.8, 0.8)),  # an arm longer than the body
     (1.2, (0.35, 0.3, 0.2)),  # 0.71 h
     (0.6, (0.2, 0.2, 0.1))],
)
def test_arm_implausibly_long_for_the_height_is_refused(height, lengths):
    with pytest.raises(SubjectError, match=r"height") as err:
        Subject(height, *lengths)
    assert "arm" in str(err.value)


@given(st.floats(1.4, 2.1), st.floats(0.35, 0.5))
def test_arms_of_plausible_proportions_are_accepted(height, ratio):
    # Segment shares as de Leva's (upper arm 38 %, forearm 36 %, hand 26 % of the arm).
    arm = ratio * height
    s = Subject(height, 0.38 * arm, 0.36 * arm, 0.26 * arm)
    assert s.upper_arm_length + s.forearm_length + s.hand_length == pytest.approx(arm)


@pytest.mark.parametrize("value", [-1, 1.5, "0", True])
def test_bad_subject_type_names_the_field(value):
    with pytest.raises(SubjectError, match="subject_type"):
        Subject(1.7, 0.3, 0.25, 0.18, subject_type=value)


@pytest.mark.realdata
def test_every_shared_subject_reads_with_its_folder_name_and_a_vrproep_type():
    root = require_shared("data", "vrproep")
    for p in sorted((root / "Raw").glob("*/userInfo.json")):
        s = Subject.from_vrproep(p)
        assert s.name == p.parent.name and s.subject_type is not None


def test_none_subject_is_a_toolkit_error_at_the_entry_points(tmp_path):
    from planners.experiment import run_experiment, simulate_reach
    from toolkit.arm.model import ArmModel
    from toolkit.errors import SynergyError
    from toolkit.recordings.replay import replay
    from toolkit.recordings.subject_files import write_subject

    for call in (lambda: ArmModel.from_subject(None), lambda: run_experiment(None),
                 lambda: simulate_reach(None, "ts", "far"), lambda: write_subject(None, tmp_path / "u.json"),
                 lambda: replay(tmp_path / "i_1.csv", None), lambda: Subject.from_vrproep(None)):
        with pytest.raises(SynergyError, match="[Ss]ubject|userInfo"):
            call()
    assert not (tmp_path / "u.json").exists()


_JSON = st.recursive(st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.floats(allow_nan=False)
                     | st.text(max_size=5), lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=3), c,
                                                                                               max_size=3),
                     max_leaves=5)


@given(st.sampled_from(sorted(S16_INFO)), _JSON)
def test_any_json_value_in_a_userinfo_field_gives_a_subject_or_a_toolkit_error(field, value):
    import tempfile
    from pathlib import Path

    from toolkit.errors import SynergyError

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "userInfo.json"
        p.write_text(json.dumps({**S16_INFO, field: value}))
        try:
            s = Subject.from_vrproep(p)
        except SynergyError as exc:
            assert str(p) in str(exc) or "userInfo" in str(exc)
        else:
            assert s.height > 0 and s.side in ("left", "right")
