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
