import math

import pytest

from tests.conftest import require_shared
from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import Prosthesis
from toolkit.arm.subject import Subject
from toolkit.arm.urdf import build_urdf
from toolkit.cli import main


def test_urdf_from_measurements_left_side(tmp_path, capsys):
    out = tmp_path / "s.urdf"
    argv = ["urdf", "--height", "1.7", "--upper-arm", "0.3", "--forearm", "0.26", "--hand", "0.18", "--side", "left",
            "-o", str(out)]
    assert main(argv) == 0
    assert out.read_text() == build_urdf(Subject(1.7, 0.3, 0.26, 0.18, side="left"))
    assert "wrote" in capsys.readouterr().out


def test_urdf_refuses_to_overwrite_without_force(tmp_path, capsys):
    out = tmp_path / "s.urdf"
    assert main(["urdf", "--from-height", "1.6", "--sex", "female", "-o", str(out)]) == 0
    before = out.read_text()
    assert main(["urdf", "--from-height", "1.9", "-o", str(out)]) == 2
    assert "--force" in capsys.readouterr().err
    assert out.read_text() == before
    assert main(["urdf", "--from-height", "1.9", "-o", str(out), "--force"]) == 0
    assert out.read_text() == build_urdf(Subject.from_height(1.9))


def test_urdf_from_vrproep_userinfo(tmp_path):
    user = require_shared("data", "vrproep", "Raw", "S1", "userInfo.json")
    out = tmp_path / "s1.urdf"
    assert main(["urdf", "--from-vrproep", str(user), "--prosthesis", "vrproep", "-o", str(out)]) == 0
    m = ArmModel.from_urdf(out)
    e = m.idx_q("elbow_flexion")[0]
    assert (m.lower[e], m.upper[e]) == pytest.approx((0.0, math.radians(145)))


def test_urdf_elbow_range_and_wrist_options(tmp_path):
    out = tmp_path / "w.urdf"
    assert main(["urdf", "--elbow-range", "10", "120", "--wrist", "-o", str(out)]) == 0
    m = ArmModel.from_urdf(out)
    assert "wrist_rotation" in m.joint_names
    e = m.idx_q("elbow_flexion")[0]
    assert (m.lower[e], m.upper[e]) == pytest.approx((math.radians(10), math.radians(120)))
    assert out.read_text() == build_urdf(m_subject := Subject.from_height(1.75, name="default"),
                                         Prosthesis(elbow_min=math.radians(10), elbow_max=math.radians(120),
                                                    wrist=True))
    assert m_subject.name == "default"


@pytest.mark.parametrize(
    ("argv", "match"),
    [(["--height", "1.7", "--upper-arm", "0.3"], "--forearm"),
     (["--height", "1.7", "--upper-arm", "0.95", "--forearm", "0.2", "--hand", "0.1"], "upper_arm_length"),
     (["--from-height", "3.2"], "height"),
     (["--from-height", "1.7", "--height", "1.7"], "one of"),
     (["--sex", "female"], "--from-height"),
     (["--elbow-range", "120", "10"], "elbow_min")],
)
def test_urdf_bad_input_is_reported_by_field(tmp_path, capsys, argv, match):
    out = tmp_path / "x.urdf"
    assert main(["urdf", *argv, "-o", str(out)]) == 2
    assert match in capsys.readouterr().err
    assert not out.exists()
