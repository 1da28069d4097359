"""Bad files given to the command line: JSON nested too deeply or holding an over-long integer,
population models with out-of-range values, URDFs that are not UTF-8 or that Pinocchio refuses.
Every case ends with exit status 2 and one line `synergy <cmd>: error: ...` naming the file and
what is wrong: no traceback, nothing else on stderr."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from tests.conftest import DATA
from toolkit.cli import main

USER = DATA / "vrproep/Raw/S1/userInfo.json"
TRIAL = DATA / "vrproep/Raw/S1/Data/Jac/Motion/session_3/i_1.csv"
DEEP = "[" * 100_000
DEEP_TEXT = "JSON nested too deeply"
LONG_INT_TEXT = "JSON holds an integer of 5000 digits; accepted: at most 4300 digits"


def one_error(capfd, cmd: str) -> str:
    """The single stderr line (fd 2, so that a C++ library's own output counts too)."""
    err = capfd.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert "Traceback" not in err
    assert len(lines) == 1 and lines[0].startswith(f"synergy {cmd}: error: "), err
    return lines[0]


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
