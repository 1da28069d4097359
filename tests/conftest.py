"""Shared test helpers: where the shared real data lives, and the skip-unless-CI rule."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
from hypothesis import settings

# Under CI: no per-example deadline on a loaded 2-core machine, and the same examples every run
# (a property failure shows up locally first, where examples are random).
settings.register_profile("ci", deadline=None, derandomize=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
DATA = ROOT / "tests" / "data"


def require_shared(*parts: str) -> Path:
    """Path under ``../shared``; skip when absent, but fail under CI, where it is always laid."""
    path = SHARED.joinpath(*parts)
    if not path.exists():
        if os.environ.get("CI"):
            pytest.fail(f"{path} is missing, and CI always has ../shared beside the clone")
        pytest.skip(f"{path} not present (the shared data sits beside the clone only in CI and dev sessions)")
    return path


def one_error(capture, cmd: str, also: tuple[str, ...] = ()) -> str:
    """The CLI's one error line for ``synergy cmd`` from ``capture`` (pytest's ``capsys``, or
    ``capfd`` so that a native library's own output on fd 2 counts too), asserting there is no
    traceback and nothing else on stderr but argparse's usage lines (or lines starting with one
    of ``also``)."""
    err = capture.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert "Traceback" not in err
    assert lines and lines[-1].startswith(f"synergy {cmd}: error: "), err
    assert all(line.startswith(("usage:", " ", *also)) for line in lines[:-1]), err  # usage, then one line
    return lines[-1]


@pytest.fixture
def shared_vrproep() -> Path:
    return require_shared("data", "vrproep")


@pytest.fixture
def exact_step_check():
    """``check(f, syn, cases, atol, codes)``: a generated synergy step ``f(q, qd_u, d, p0) ->
    (qd_p, v_perp, e_perp, active code)`` against ``syn.step`` on each ``(q, qd_u)`` of ``cases``,
    within ``atol``, the active code naming the elbow bound the exact solver reports (``codes``:
    the generator's ``ACTIVE_CODES``); returns the set of bound kinds seen (None: none active)."""
    import numpy as np

    def check(f, syn, cases, atol: float, codes) -> set:
        kinds = set()
        for q, qd_u in cases:
            ref = syn.step(q, qd_u)
            qd_p, v_perp, e_perp, active = (np.asarray(x).ravel() for x in f(q, qd_u, syn.d, syn.p0))
            np.testing.assert_allclose(qd_p, ref.qd_p, atol=atol)
            np.testing.assert_allclose(v_perp, ref.v_perp, atol=atol)
            np.testing.assert_allclose(e_perp, ref.e_perp, atol=atol)
            kind = codes[int(active[0])]
            assert ref.active == (() if kind is None else (("elbow_flexion", kind),))
            kinds.add(kind)
        return kinds

    return check


@pytest.fixture(scope="session")
def shared_fit():
    """``(root, model, recorded)``: the shared VRProEP logs, the population model calibrated on all
    their subjects (once per session: 15-20 s) and their trials' recorded completion times and C7
    displacements (:func:`planners.crossval.recorded_trials`), from one reading of the logs."""
    from planners.calibrate import calibrate, last_per_cell
    from planners.crossval import recorded_trials
    from toolkit.recordings.trial_files import find_trials

    root = require_shared("data", "vrproep")
    selected = last_per_cell(find_trials(root))
    return root, calibrate(root, fallback=None, selected=selected), recorded_trials(root, selected)


@pytest.fixture(scope="session")
def shared_analysis(tmp_path_factory):
    """``(result, seed)``: :func:`toolkit.analysis.dataset.analyze` of the shared VRProEP logs
    (once per session), and ``seed(out)``, which copies the per-trial cache that run wrote into
    ``out/.cache``: a ``synergy analyze`` of the shared logs into ``out`` then takes every trial
    from it (the cache is keyed by the logs' paths, sizes and times, not by the output folder)."""
    from toolkit.analysis.dataset import analyze

    cache = tmp_path_factory.mktemp("shared-analysis") / "cache"
    result = analyze(require_shared("data", "vrproep"), cache_dir=cache, workers=2)

    def seed(out: Path) -> Path:
        shutil.copytree(cache, Path(out) / ".cache")
        return Path(out)

    return result, seed


@pytest.fixture(scope="session")
def dask_cluster():
    """A Dask ``LocalCluster`` on the loopback, started once per session (each test makes a client
    of its own): one worker process with two threads, forked from this one (a spawned worker would
    spend seconds importing the toolkit again); the tasks still travel pickled over TCP."""
    distributed = pytest.importorskip("distributed")
    import dask

    with dask.config.set({"distributed.worker.multiprocessing-method": "fork"}), distributed.LocalCluster(
            n_workers=1, threads_per_worker=2, processes=True, host="127.0.0.1", dashboard_address=None,
            protocol="tcp") as cluster:
        yield cluster


# The slowest files, slowest first (seconds per file in `make test`'s durations). pytest-xdist's
# ``--dist loadfile`` hands a whole file to one worker and, unless told not to
# (``--no-loadscope-reorder`` in pyproject's addopts), orders the files by their number of tests: a
# slow file of few tests then starts last and the other worker waits for it.
SLOW_FILES = ("test_report.py", "test_calibrate.py", "test_online.py", "test_analysis.py", "test_interrupt.py",
              "test_paper_stats.py", "test_figure_text.py", "test_reach.py", "test_browser.py", "test_examples.py")


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(SLOW_FILES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: the rest keep their order
