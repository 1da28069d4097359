"""Bad files given to the command line: JSON nested too deeply or holding an over-long integer,
population models with out-of-range values, URDFs that are not UTF-8 or that Pinocchio refuses.
Every case ends with exit status 2 and one line `synergy <cmd>: error: ...` naming the file and
what is wrong: no traceback, nothing else on stderr."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from tests.conftest import DATA, one_error
from toolkit.cli import main

USER = DATA / "vrproep/Raw/S1/userInfo.json"
TRIAL = DATA / "vrproep/Raw/S1/Data/Jac/Motion/session_3/i_1.csv"
DEEP = "[" * 100_000
DEEP_TEXT = "JSON nested too deeply"
LONG_INT_TEXT = "JSON holds an integer of 5000 digits; accepted: at most 4300 digits"


def long_int_user(path: Path) -> Path:
    info = json.loads(USER.read_text())
    text = json.dumps(info).replace('"lefty"', '"weight": ' + "7" * 5000 + ', "lefty"')
    path.write_text(text)
    return path


@pytest.fixture
def json_files(tmp_path: Path) -> dict[str, Path]:
    deep = tmp_path / "deep.json"
    deep.write_text(DEEP)
    long_int = long_int_user(tmp_path / "long_int.json")
    sets = {}
    for name, src in (("deep_set", deep), ("long_int_set", long_int)):
        root = tmp_path / name
        shutil.copytree(DATA / "vrproep/Raw", root / "Raw")
        shutil.copy(src, root / "Raw/S1/userInfo.json")
        sets[name] = root
    return {"deep": deep, "long_int": long_int, **sets, "out": tmp_path / "out"}


JSON_CASES = [
    (["urdf", "--user", "{deep}", "-o", "{out}/x.urdf"], "urdf", "{deep}: " + DEEP_TEXT),
    (["urdf", "--user", "{long_int}", "-o", "{out}/x.urdf"], "urdf", "{long_int}: " + LONG_INT_TEXT),
    (["codegen", "--user", "{deep}", "-o", "{out}"], "codegen", "{deep}: " + DEEP_TEXT),
    (["verify", "--user", "{long_int}"], "verify", "{long_int}: " + LONG_INT_TEXT),
    (["replay", str(TRIAL), "--user", "{deep}"], "replay", "{deep}: " + DEEP_TEXT),
    (["replay", str(TRIAL), "--user", "{long_int}"], "replay", "{long_int}: " + LONG_INT_TEXT),
    (["analyze", "{deep_set}", "-o", "{out}"], "analyze", "{deep_set}/Raw/S1/userInfo.json: " + DEEP_TEXT),
    (["analyze", "{long_int_set}", "-o", "{out}"], "analyze", "{long_int_set}/Raw/S1/userInfo.json: " + LONG_INT_TEXT),
    (["plot", "{deep_set}", "-o", "{out}/p.png"], "plot", "{deep_set}/Raw/S1/userInfo.json: " + DEEP_TEXT),
    (["simulate", "--model", "{deep}", "-o", "{out}"], "simulate", "{deep}: " + DEEP_TEXT),
    (["simulate", "--model", "{long_int}", "-o", "{out}"], "simulate", "{long_int}: " + LONG_INT_TEXT),
    (["report", "--claims", "{deep}", str(DATA / "vrproep"), "-o", "{out}"], "report", "{deep}: " + DEEP_TEXT),
]


def case_id(argv: list[str]) -> str:
    """``urdf deep``: the command and the file placeholders of a case."""
    return " ".join([argv[0], *(a.strip("{}") for a in argv if a.startswith("{") and a != "{out}")])


@pytest.mark.parametrize("argv, cmd, expected", JSON_CASES, ids=[case_id(c[0]) for c in JSON_CASES])
def test_json_too_deep_or_with_a_too_long_integer_is_one_line_naming_the_file(json_files, capfd, argv, cmd,
                                                                              expected):
    fill = {k: str(v) for k, v in json_files.items()}
    assert main([a.format(**fill) for a in argv]) == 2
    assert expected.format(**fill) in one_error(capfd, cmd)
    assert not json_files["out"].exists() or not any(json_files["out"].rglob("*.*"))


# --- population models (simulate --model) -----------------------------------------------------

SHIPPED_MODEL = Path(__file__).resolve().parents[1] / "planners/population_model.json"


def _set(*path_and_value):
    *path, value = path_and_value

    def edit(data: dict) -> None:
        node = data
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value

    return edit


MODEL_CASES = [
    # (edit of the shipped model, --population N or None, text the message must contain)
    (_set("population", "AB.time_a", "mean", 1e308), None,
     "population['AB.time_a'].mean: 1e+308; accepted: a finite number in [-60, 60] s"),
    (_set("population", "AB.time_a", "mean", 1e308), 2, "population['AB.time_a'].mean: 1e+308"),
    (_set("population", "TS.time_b", "sd", -0.5), None,
     "population['TS.time_b'].sd: -0.5; accepted: null (no spread) or a finite number in [0, 100] s/m"),
    (_set("population", "TS.time_b", "sd", -0.5), 2, "population['TS.time_b'].sd: -0.5"),
    (_set("population", "anthropometry.height", "sd", 1e300), 2, "population['anthropometry.height'].sd: 1e+300"),
    (_set("population", "hinge.hinge_zeta", "max", float("inf")), None, "population['hinge.hinge_zeta'].max: inf"),
    (_set("population", "JS.reaction", "mean", 0.5), None,
     "population['JS.reaction']: mean 0.5 outside its range [min 0.0, max 0.2444444]; accepted: min <= mean <= max"),
    (_set("population", "TS.speed", {"mean": 1.0}), None,
     "population['TS.speed']: not a parameter of this toolkit; accepted: TS.<name>, name one of time_a"),
    (_set("covariance", "EP.time", "mean", [700.0, 700.0]), 2,
     "covariance['EP.time'].mean[0] (log t_f(d1) (log s)): 700.0; accepted: [-4.61, 4.09]"),
    (_set("covariance", "EP.c7", "cov", [[1.0, 0.0], [0.0, -1.0]]), 2,
     "covariance['EP.c7'].cov: [[1.0, 0.0], [0.0, -1.0]]; accepted: a symmetric positive semi-definite"),
]


@pytest.mark.parametrize("edit, population, expected", MODEL_CASES,
                         ids=[f"{c[2].split(':')[0]} population={c[1]}" for c in MODEL_CASES])
def test_out_of_range_model_values_are_one_line_naming_file_parameter_and_value(tmp_path, capfd, edit, population,
                                                                               expected):
    data = json.loads(SHIPPED_MODEL.read_text())
    edit(data)
    model = tmp_path / "m.json"
    model.write_text(json.dumps(data))
    out = tmp_path / "out"
    argv = ["simulate", "--model", str(model), "--target", "far", "--modality", "ts", "--iterations", "1",
            "-o", str(out)]
    if population is not None:
        argv += ["--population", str(population)]
    assert main(argv) == 2
    assert f"{model}: {expected}" in one_error(capfd, "simulate")
    assert not out.exists() or not any(out.rglob("*.*"))


def test_the_shipped_and_a_freshly_fitted_model_still_load(tmp_path):
    from planners.calibrate import calibrate
    from planners.population import PopulationModel, default_model

    assert PopulationModel.load(SHIPPED_MODEL).population == default_model().population
    one_subject = calibrate(DATA / "vrproep", fallback=None)  # no spreads: sd null
    again = PopulationModel.load(one_subject.save(tmp_path / "m.json"))
    assert again.population == one_subject.population


# --- URDFs (preview, view, verify --urdf) -------------------------------------------------------

CYCLE = ('<robot name="r"><link name="a"/><link name="b"/>'
         '<joint name="j1" type="fixed"><parent link="a"/><child link="b"/></joint>'
         '<joint name="j2" type="fixed"><parent link="b"/><child link="a"/></joint></robot>')
URDFS = {
    "utf16.urdf": '<robot name="r"><link name="a"/></robot>'.encode("utf-16"),
    "binary.urdf": bytes(range(256)) * 4,
    "nolinks.urdf": b'<robot name="r"></robot>',
    "deep.urdf": b'<robot name="r">' + b"<a>" * 100_000 + b"</a>" * 100_000 + b"</robot>",
    "cycle.urdf": CYCLE.encode(),
    "nanbox.urdf": b'<robot name="r"><link name="a"><visual><geometry><box size="nan 1 1"/></geometry></visual>'
                   b'</link></robot>',
    "passwd.urdf": b'<robot name="r"><link name="a"><visual><geometry><mesh filename="/etc/passwd"/></geometry>'
                   b'</visual></link></robot>',
}
URDF_CASES = [
    # (file, commands, text the message must contain after "<path>: ")
    ("utf16.urdf", ("preview", "view", "verify"), "not a UTF-8 text file (invalid start byte at byte 0)"),
    ("binary.urdf", ("preview", "view", "verify"), "not a UTF-8 text file (invalid start byte at byte 128)"),
    ("nolinks.urdf", ("preview", "view"), "Pinocchio could not build the model (No link elements found in urdf file"),
    ("nolinks.urdf", ("verify",), "no <link> element directly under <robot> (it is empty); a URDF needs at least one"),
    ("deep.urdf", ("preview",), "Pinocchio could not build the model (Error=XML_ELEMENT_DEPTH_EXCEEDED"),
    ("deep.urdf", ("verify",), "no <link> element directly under <robot> (it holds <a>)"),
    ("cycle.urdf", ("preview", "view"), "Pinocchio could not build the model (Failed to find root link"),
    ("cycle.urdf", ("verify",), "expected one root link, found none: every link is a joint's child (a kinematic "
                                "cycle through link 'a')"),
    ("nanbox.urdf", ("preview", "view", "verify"), "urdfdom could not parse part of the URDF, building the model "
     "(Unable to parse component [nan] to a double (while parsing a vector value); Could not parse visual element "
     "for Link [a])"),
    ("passwd.urdf", ("preview", "view"), "link 'a' visual mesh '/etc/passwd': cannot be loaded (Could not load "
     "resource /etc/passwd; No suitable reader found for the file format of file \"/etc/passwd\".)"),
]
URDF_ARGV = {"preview": ["preview", "--urdf", "{urdf}", "-o", "{out}/p.html"],
             "view": ["view", "--urdf", "{urdf}", "--stop-after", "1"],
             "verify": ["verify", "--urdf", "{urdf}"]}


@pytest.mark.parametrize("name, cmd, expected", [(n, c, e) for n, cmds, e in URDF_CASES for c in cmds],
                         ids=[f"{c} {n}" for n, cmds, _ in URDF_CASES for c in cmds])
def test_bad_urdf_is_one_line_naming_the_file_and_what_is_wrong(tmp_path, capfd, name, cmd, expected):
    urdf = tmp_path / name
    urdf.write_bytes(URDFS[name])
    out = tmp_path / "out"
    assert main([a.format(urdf=urdf, out=out) for a in URDF_ARGV[cmd]]) == 2
    assert f"{urdf}: {expected}" in one_error(capfd, cmd)  # urdfdom's own "Error:" lines folded into it
    assert not out.exists()


def test_fd2_is_restored_and_other_native_output_passed_on(capfd):
    import os

    from toolkit.runtime import native_stderr

    with native_stderr.capture() as out:
        os.write(2, b"Warning: a native warning\nError:   a native error\n         at line 3 in /x.cpp\n")
    assert out.errors == ["a native error"]
    assert capfd.readouterr().err == ""  # captured, not shown
    native_stderr.pass_on(out)
    assert "Warning: a native warning" in capfd.readouterr().err
    with pytest.raises(KeyboardInterrupt), native_stderr.capture():
        raise KeyboardInterrupt
    os.write(2, b"after\n")  # fd 2 is the terminal's (here pytest's) again
    assert capfd.readouterr().err == "after\n"
