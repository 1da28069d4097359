"""The package's public API: every name of ``toolkit.__all__`` imports, loaded on first use."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import toolkit

ROOT = Path(__file__).resolve().parents[1]


def _python(code: str) -> str:
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True, capture_output=True,
                          text=True).stdout.strip()


@pytest.mark.parametrize("name", toolkit.__all__)
def test_every_public_name_imports(name):
    exec(f"from toolkit import {name}", {})
    assert name in dir(toolkit)


def test_import_toolkit_loads_no_heavy_library():
    loaded = _python("import sys, toolkit, toolkit.cli; toolkit.cli.build_parser(); "
                     "print(' '.join(m for m in ('pinocchio', 'casadi', 'scipy', 'statsmodels', 'matplotlib', "
                     "'trimesh', 'pandas') if m in sys.modules))")
    assert loaded == ""


def test_toolkit_replay_is_the_replay_function_in_any_import_order():
    for code in ("import toolkit; from toolkit import replay; import toolkit.recordings.replay",
                 "import toolkit.recordings.replay; from toolkit import replay",
                 "from toolkit import agreement, replay; import toolkit"):
        out = _python(code + "; import toolkit as t, toolkit.recordings.replay as m; print(t.replay is replay, "
                             "replay is m.replay, replay.__module__, t.agreement is m.agreement)")
        assert out == "True True toolkit.recordings.replay True", code


def test_unknown_names_are_attribute_errors():
    with pytest.raises(AttributeError, match="has no attribute 'no_such_thing'"):
        toolkit.no_such_thing  # noqa: B018
    with pytest.raises(ImportError):
        exec("from toolkit import no_such_thing", {})
