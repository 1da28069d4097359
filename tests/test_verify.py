"""``synergy verify``: the checks pass on sound models and the planar check fails, by name and with
exit status 1, on a model whose elbow axis is tilted out of the arm's plane."""

from __future__ import annotations

import numpy as np
import pytest

from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import Prosthesis
from toolkit.arm.subject import DEFAULT_SUBJECT, Subject
from toolkit.arm.urdf import build_urdf
from toolkit.cli import main
from toolkit.synergy import verify


def statuses(checks) -> dict[str, str]:
    return {c.name: c.status for c in checks}


def test_default_subject_passes_every_check_with_measured_errors(capsys):
    assert main(["verify"]) == 0
    out = capsys.readouterr().out
    for name in ("jacobian_fd", "symbolic_fk", "planar_closed_form", "c_step", "limits_random_walk",
                 "clearance_neutral"):
        line = next(row for row in out.splitlines() if row.startswith(name))
        assert " PASS " in line or " SKIP " in line, line
    assert "FAIL" not in out


def test_left_subject_with_elbow_and_wrist_passes():
    arm = ArmModel.from_subject(Subject.from_height(1.62, sex="female", side="left"), Prosthesis(wrist=True))
    checks = verify.verify(arm)
    st = statuses(checks)
    assert "FAIL" not in st.values(), verify.table(checks)
    assert st["planar_closed_form"] == st["limits_random_walk"] == st["clearance_neutral"] == "PASS"
    assert st["c_step"] == "SKIP"  # the generated C step has one prosthetic joint
    walk = next(c for c in checks if c.name == "limits_random_walk")
    assert " 0 at a limit" not in walk.detail  # the walk did reach the limits it checks


def test_human_description_passes(capsys):
    assert main(["verify", "--urdf", "human_description"]) == 0
    out = capsys.readouterr().out
    assert "human.urdf" in out and "FAIL" not in out


def tilted_elbow_urdf(tmp_path, axis=(0.0, 0.3, 0.953939201416946)):
    """The default subject's URDF with the elbow axis tilted towards the upper arm: the forearm
    then sweeps a cone, not the shoulder-elbow-hand plane."""
    text = build_urdf(DEFAULT_SUBJECT)
    i = text.index('<joint name="elbow_flexion"')
    j = text.index("</joint>", i)
    assert np.isclose(np.linalg.norm(axis), 1.0)
    tilted = text[i:j].replace('<axis xyz="0 0 1"/>', f'<axis xyz="{axis[0]} {axis[1]} {axis[2]}"/>')
    path = tmp_path / "tilted.urdf"
    path.write_text(text[:i] + tilted + text[j:])
    return path


def test_elbow_tilted_out_of_the_arm_plane_fails_the_planar_check(tmp_path, capsys):
    assert main(["verify", "--urdf", str(tilted_elbow_urdf(tmp_path))]) == 1
    out = capsys.readouterr().out
    row = next(r for r in out.splitlines() if r.startswith("planar_closed_form"))
    assert " FAIL " in row
    assert float(row.split()[2]) > 1e-3  # the measured relative error is printed
    assert "FAILED: planar_closed_form" in out
    assert next(r for r in out.splitlines() if r.startswith("jacobian_fd")).split()[1] == "PASS"


def test_bad_verify_options_are_one_clear_line(tmp_path, capsys):
    assert main(["verify", "--groups", "trunk=a"]) == 2
    assert "--groups and --frames apply to --urdf only" in capsys.readouterr().err
    assert main(["verify", "--urdf", str(tmp_path / "none.urdf")]) == 2
    assert "cannot read URDF" in capsys.readouterr().err
    path = tilted_elbow_urdf(tmp_path)
    assert main(["verify", "--urdf", str(path), "--groups", "shoulder"]) == 2
    assert "not NAME=a,b" in capsys.readouterr().err


@pytest.mark.parametrize("spec,expected", [("trunk=a,b;shoulder=c", {"trunk": ["a", "b"], "shoulder": ["c"]})])
def test_group_spec_parses(spec, expected):
    from toolkit.cli.verify import _pairs

    assert _pairs(spec, "--groups") == expected
