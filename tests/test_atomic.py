import os
import stat

import pytest

from toolkit.errors import OutputExistsError
from toolkit.io.atomic import write_atomic


def test_written_file_has_the_mode_open_would_give(tmp_path):
    umask = os.umask(0o022)
    try:
        path = write_atomic(tmp_path / "a.txt", "x")
    finally:
        os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644


def test_existing_file_is_kept_without_force_and_no_temporary_is_left(tmp_path):
    path = write_atomic(tmp_path / "a.bin", b"first")
    with pytest.raises(OutputExistsError, match="--force"):
        write_atomic(path, b"second")
    assert path.read_bytes() == b"first"
    write_atomic(path, b"second", force=True)
    assert path.read_bytes() == b"second"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bin"]


def test_a_ctrl_c_during_publishing_arrives_after_the_whole_set(tmp_path, monkeypatch):
    import signal

    from toolkit.io import atomic

    stage, out = tmp_path / "stage", tmp_path / "out"
    stage.mkdir()
    out.mkdir()
    for name in ("a.csv", "b.csv", "c.png"):
        (stage / name).write_text(name)
    real_replace, calls = os.replace, []

    def replace(src, dst):
        calls.append(dst)
        if len(calls) == 1:
            signal.raise_signal(signal.SIGINT)  # Ctrl-C after the first rename
        real_replace(src, dst)

    monkeypatch.setattr(atomic.os, "replace", replace)
    # Python's own Ctrl-C handler, whatever an earlier test in this worker process left installed
    # (under SIG_DFL the held signal would end the process, as it would a program without one).
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            atomic.publish_files(stage, out)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert sorted(p.name for p in out.iterdir()) == ["a.csv", "b.csv", "c.png"]  # none left behind


def test_a_replaced_tree_is_removed_even_when_ctrl_c_comes_during_its_removal(tmp_path, monkeypatch):
    import shutil
    import signal

    from toolkit.io import atomic

    dest, staged = tmp_path / "out" / "tree", tmp_path / "out" / "new"
    for folder, text in ((dest, "old"), (staged, "new")):
        folder.mkdir(parents=True)
        (folder / "a.csv").write_text(text)
    real_rmtree = shutil.rmtree

    def rmtree(path, *args, **kwargs):
        signal.raise_signal(signal.SIGINT)  # Ctrl-C while the replaced tree is being removed
        real_rmtree(path, *args, **kwargs)

    monkeypatch.setattr(atomic.shutil, "rmtree", rmtree)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            atomic.publish_tree(staged, dest, force=True)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert (dest / "a.csv").read_text() == "new"
    assert sorted(p.name for p in dest.parent.iterdir()) == ["tree"]  # no copy of the old tree


def test_a_replaced_tree_left_by_a_killed_run_is_a_stale_staging_folder(tmp_path):
    import subprocess
    import sys

    from toolkit.io.atomic import STAGING, remove_stale

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    left = tmp_path / f"{STAGING}{int(dead.stdout)}-abc" / "tree"  # as publish_tree names it
    left.mkdir(parents=True)
    assert [p.name for p, _ in remove_stale(tmp_path)] == [left.parent.name]
    assert list(tmp_path.iterdir()) == []


def test_a_stop_signal_right_after_the_rename_is_not_turned_into_a_missing_file_error(tmp_path, monkeypatch):
    from toolkit.io import atomic

    real_replace = os.replace

    def replace_then_stop(src, dst):
        real_replace(src, dst)
        raise KeyboardInterrupt  # the signal's handler runs as the rename returns

    monkeypatch.setattr(atomic.os, "replace", replace_then_stop)
    with pytest.raises(KeyboardInterrupt):
        write_atomic(tmp_path / "a.csv", "x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv"]
