"""Checks of command-line values shared by the subcommands (not a subcommand).

Number and name checks are argparse ``type=`` functions: a bad value is argparse's usage
error (exit 2) naming the option and the value as given. Path checks run first thing in a
subcommand, before any work, and raise ``SynergyInputError`` naming the option and the path.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
from pathlib import Path

from toolkit.errors import SynergyInputError

_C_IDENTIFIER = re.compile(r"[A-Za-z](?:[A-Za-z0-9]|_(?!_)){0,62}")
_NAME = re.compile(r"[^\W_][\w.-]{0,63}")


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None


def seed(text: str) -> int:
    """A random seed: an integer >= 0 (numpy's seeds)."""
    value = _int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text} is negative; accepted: an integer >= 0")
    return value


def count(text: str) -> int:
    """A count of things (iterations, processes, trials): an integer >= 1."""
    value = _int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text}; accepted: an integer >= 1")
    return value


def port(text: str) -> int:
    """A TCP port to listen on: an integer in 1024..65535 (no privileged port)."""
    value = _int(text)
    if not 1024 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"{text}; accepted: a port number in 1024..65535")
    return value


def add_reading_options(p: argparse.ArgumentParser) -> None:
    """``--skip-bad`` and ``--no-cache``: how a command reading a data set's logs treats a bad log
    and the per-trial cache (``analyze``, ``report``)."""
    p.add_argument("--skip-bad", action="store_true", help="leave out unreadable trial files (listed)")
    p.add_argument("--no-cache", action="store_true", help="do not read or write the per-trial cache (DIR/.cache)")


def add_processes_option(p) -> None:
    """``--processes P`` of the data-set commands (``analyze``, ``report``, ``counterfactual``) and
    ``simulate``: the local worker processes, default :func:`toolkit.runtime.executor.default_workers` (2,
    or fewer CPUs). The results do not depend on it."""
    p.add_argument("--processes", type=count, default=None, metavar="P",
                   help="local worker processes (default 2, or the number of CPUs if fewer); same results")


def add_subject_options(p, pool_help: str, subjects_help: str = "only these subjects (comma-separated)") -> None:
    """``--subjects``, ``--exclude`` and ``--pool-case-studies`` of the commands that read a data set
    (``analyze``, ``report``, ``plot``), which choose the subjects as the analysis does;
    ``pool_help`` says what pooling the case studies does in the command."""
    p.add_argument("--subjects", type=comma_list, metavar="S1,S2,...", help=subjects_help)
    p.add_argument("--exclude", type=comma_list, metavar="S1,S2,...",
                   help="leave these subjects out (comma-separated)")
    p.add_argument("--pool-case-studies", action="store_true", help=pool_help)


def samples(text: str) -> int:
    """A number of samples (a lag): an integer >= 0."""
    value = _int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text} is negative; accepted: an integer >= 0 (samples)")
    return value


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def _within(text: str, lo: float, hi: float, unit: str, why: str) -> float:
    value = _float(text)
    if not (math.isfinite(value) and lo <= value <= hi):
        raise argparse.ArgumentTypeError(f"{text}; accepted: a number in {lo:g}..{hi:g} {unit} ({why})")
    return value


RATE_HZ = (10.0, 10_000.0)
"""``codegen --rate``, Hz: what a prosthesis controller runs at (the VR platform 90 Hz, embedded
motor loops up to a few kHz). Below 10 Hz the elbow (3 rad/s) would move over 17 deg per step, which
the step's position-limit bound and the straight-line model do not describe."""
DAMPING_M2 = (1e-15, 1e-2)
"""``codegen --damping``, m^2: from the synergy's floor (``toolkit.synergy.bounded_qp.DAMPING_FLOOR``:
a smaller value would be raised to it, silently) to 1e-2, i.e. a damping length of 0.1 m; the
elbow's lever |P J_p|^2 is at most (l_l)^2, 0.13 m^2 for the default subject, and a larger damping
would distort the synergy instead of regularising it near a singularity."""
GAIN_PER_S = (0.0, 100.0)
"""``codegen --gain``, 1/s: 0 (open loop, the paper's) to 100, a 10 ms time constant on the
perpendicular hand error, faster than the arm moves (a larger gain only amplifies tracker noise).
It must also not exceed the control rate (checked by the command, which knows both)."""


def control_rate(text: str) -> float:
    """A control rate, Hz, within :data:`RATE_HZ`."""
    return _within(text, *RATE_HZ, "Hz", "a prosthesis controller's rate")


def damping(text: str) -> float:
    """A least-squares damping, m^2, within :data:`DAMPING_M2`."""
    return _within(text, *DAMPING_M2, "m^2", "the synergy's floor up to a 0.1 m damping length")


def gain(text: str) -> float:
    """A closed-loop gain, 1/s, within :data:`GAIN_PER_S`."""
    return _within(text, *GAIN_PER_S, "1/s", "0 is open loop; 100 is a 10 ms time constant")


def name(text: str) -> str:
    """A name that becomes a file or folder name: a letter or digit, then letters, digits,
    ``_ . -`` (at most 64 characters); never ``..`` nor a path separator."""
    if not _NAME.fullmatch(text) or ".." in text:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not accepted as a name (it names files): a letter or digit, then letters, digits, "
            "'_', '.', '-', at most 64 characters, no '..' or '/'")
    return text


def folder_name(value: str, source: str) -> str:
    """``value`` (a name from a file, e.g. a userInfo id) if :func:`name` accepts it, else
    ``SynergyInputError`` naming ``source``."""
    try:
        return name(value)
    except argparse.ArgumentTypeError as exc:
        raise SynergyInputError(f"{source}: subject name {exc}") from None


def c_identifier(text: str) -> str:
    """A C function name: an identifier that is not a C keyword, in the form CasADi's code
    generator accepts (a letter, then letters, digits and single ``_``; at most 63 characters;
    not ``null``, ``jac``, ``hess``)."""
    if not _C_IDENTIFIER.fullmatch(text):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not accepted as a C function name: a letter, then letters, digits and single '_' "
            "(at most 63 characters)")
    from toolkit.synergy.codegen import C_KEYWORDS  # here: casadi loads only for `synergy codegen`

    if text in C_KEYWORDS:
        raise argparse.ArgumentTypeError(f"{text!r} is a C keyword (or reserved by CasADi); choose another name")
    return text


def split_list(text: str, option: str) -> list[str]:
    """The items of the comma-separated list ``text`` (blanks around them stripped), else
    ``SynergyInputError`` naming ``option``: an empty item (``S1,``, ``,``, ``''``) is an error,
    never dropped nor read as "all"."""
    items = [item.strip() for item in text.split(",")]
    if not all(items):
        raise SynergyInputError(f"{option} {text!r}: an empty item; accepted: one or more values separated by "
                                "commas, e.g. a,b")
    return items


def comma_list(text: str) -> list[str]:
    """A comma-separated list on the command line (argparse ``type=``: ``--subjects S1,S2``,
    ``--target far,close``): :func:`split_list`, an empty item being argparse's usage error."""
    try:
        return split_list(text, "")
    except SynergyInputError as exc:
        raise argparse.ArgumentTypeError(str(exc).lstrip()) from None


def path(text: str) -> str:
    """A file or folder path on the command line (argparse ``type=``): the text as given, unless
    it is empty or blank, which ``Path`` would read as the current folder (``-o ''`` wrote there),
    or holds a NUL byte."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"{text!r} is empty; accepted: a file or folder path")
    if "\0" in text:  # no file system takes one; os calls raise ValueError, not OSError
        raise argparse.ArgumentTypeError(f"{text!r} holds a NUL byte; accepted: a file or folder path")
    return text


def existing_folder(text: str) -> str:
    """An existing folder (argparse ``type=``, e.g. ``--package-dir``)."""
    path = Path(text)
    if not text.strip() or not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: {'is a file, expected' if path.exists() else 'no such'} folder")
    return text


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _not_writable(folder: Path) -> str:
    """Why ``folder`` cannot be written in: its file system is mounted read-only, or permissions."""
    try:
        if os.statvfs(folder).f_flag & os.ST_RDONLY:
            return "read-only file system"
    except OSError:
        pass
    return "permission denied"


def output_folder(path: str | Path, option: str = "-o") -> Path:
    """``path`` usable as an output folder (existing or creatable and writable), else
    ``SynergyInputError`` naming ``option``; nothing is created, but the staging folders an ended
    run left in it are removed (:func:`remove_leftovers`)."""
    path = Path(path)
    if path.exists():
        if not path.is_dir():
            raise SynergyInputError(f"{option} {path}: is a file, expected a folder")
        if not os.access(path, os.W_OK | os.X_OK):
            raise SynergyInputError(f"{option} {path}: {_not_writable(path)} (folder not writable)")
        remove_leftovers(path)
        return path
    base = _nearest_existing(path.parent if str(path.parent) else Path("."))
    if not base.is_dir():
        raise SynergyInputError(f"{option} {path}: {base} is a file, where a folder is needed")
    if not os.access(base, os.W_OK | os.X_OK):
        raise SynergyInputError(f"{option} {path}: {_not_writable(base)} (cannot create it in {base})")
    return path


def output_file(path: str | Path, option: str = "-o") -> Path:
    """``path`` usable as an output file (not a folder, its folder existing or creatable and
    writable), else ``SynergyInputError`` naming ``option``; nothing is created."""
    path = Path(path)
    if path.is_dir():
        raise SynergyInputError(f"{option} {path}: is a folder, expected a file name")
    base = _nearest_existing(path.parent if str(path.parent) else Path("."))
    if not base.is_dir():
        raise SynergyInputError(f"{option} {path}: {base} is a file, where a folder is needed")
    if not os.access(base, os.W_OK | os.X_OK):
        raise SynergyInputError(f"{option} {path}: {_not_writable(base)} (cannot write in {base})")
    return path


def input_file(path: str | Path, option: str) -> Path:
    """``path`` an existing, readable file, else ``SynergyInputError`` naming ``option``."""
    path = Path(path)
    if not path.exists():
        base = _nearest_existing(path.parent if str(path.parent) else Path("."))
        if base.exists() and not base.is_dir():
            raise SynergyInputError(f"{option} {path}: {base} is a file, where a folder is needed")
        raise SynergyInputError(f"{option} {path}: no such file")
    if path.is_dir():
        raise SynergyInputError(f"{option} {path}: is a folder, expected a file")
    if not os.access(path, os.R_OK):
        raise SynergyInputError(f"{option} {path}: permission denied")
    return path


def input_folder(path: str | Path, option: str) -> Path:
    """``path`` an existing, readable folder, else ``SynergyInputError`` naming ``option``."""
    path = Path(path)
    if not path.exists():
        raise SynergyInputError(f"{option} {path}: no such folder")
    if not path.is_dir():
        raise SynergyInputError(f"{option} {path}: is a file, expected a folder")
    if not os.access(path, os.R_OK | os.X_OK):
        raise SynergyInputError(f"{option} {path}: permission denied")
    return path


def seconds(text: str) -> float:
    """A duration or timeout, s: a finite number > 0."""
    value = _float(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text}; accepted: a number of seconds > 0")
    return value


def csv_path(text: str) -> str:
    """A CSV file to write: a path whose name ends in ``.csv``."""
    path(text)
    if not text.lower().endswith(".csv") or text.endswith(("/", os.sep)):
        raise argparse.ArgumentTypeError(f"{text!r}: accepted: a file name ending in .csv")
    return text


def remove_leftovers(folder: str | Path, prefix: str | None = None) -> None:
    """Remove the staging folders in ``folder`` that an ended run left (killed, or stopped at once
    by a second signal; :func:`toolkit.io.atomic.remove_stale`), one line on stderr for each;
    ``prefix`` (default: ``staged_output``'s) names them."""
    from toolkit.cli.printing import one_line
    from toolkit.io.atomic import STAGING, remove_stale

    for stale, pid in remove_stale(folder, STAGING if prefix is None else prefix):
        print(one_line(f"removed {stale}: a staging folder left by a run that ended (pid {pid})"), file=sys.stderr)


def _inside(inner: Path, outer: Path) -> bool:
    return inner == outer or outer in inner.parents


def dataset_of(path: str | Path) -> Path:
    """The data set folder holding ``path`` (a trial log or userInfo.json in the VRProEP layout:
    the folder above ``Raw``), else ``path`` itself."""
    path = Path(path)
    for folder in Path(os.path.abspath(path)).parents:
        if folder.name == "Raw":
            return folder.parent
    return path


def output_outside_input(output: str | Path, inputs: dict[str, str | Path], option: str = "-o",
                         holding: bool = True, same: bool = False) -> None:
    """``SynergyInputError`` naming ``option``, the output path and the input if the output
    ``output`` is inside one of ``inputs`` (data sets or files, keyed by the argument that names
    them), or, with ``holding``, holds one: writing there changes the data being read (a later run
    reads the outputs as data, or ``--force`` replaces the input with the outputs). ``same``: the
    output may be an input folder itself (``simulate`` adds a subject to a data set). Symbolic
    links are resolved; nothing need exist yet."""
    out = Path(output).resolve()
    for what, given in inputs.items():
        src = Path(given).resolve()
        if _inside(out, src) and not (same and out == src):
            raise SynergyInputError(f"{option} {output}: inside the input {what} {given}; write the outputs "
                                    "outside it")
        if holding and _inside(src, out):
            raise SynergyInputError(f"{option} {output}: holds the input {what} {given}; write the outputs "
                                    "to a folder that does not contain it")


def free_port(port: int | None, option: str = "--port") -> None:
    """``SynergyInputError`` naming ``option`` if ``port`` (None: any free one) cannot be listened
    on at 127.0.0.1 now: said before the scene is built, not after."""
    import socket

    if port is None:
        return
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        try:
            sock.bind(("127.0.0.1", port))
        except OSError as exc:
            raise SynergyInputError(f"{option} {port}: cannot listen on 127.0.0.1 ({exc.strerror or exc}); choose "
                                    f"another port, or leave {option} out for the first free one") from None


def playback_speed(text: str) -> float:
    """A playback speed, 0.01..100 (1 = real time)."""
    return _within(text, 0.01, 100.0, "x real time", "1 is real time")


def sweep_seconds(text: str) -> float:
    """The length of a URDF's joint sweep, 0.5..600 s."""
    return _within(text, 0.5, 600.0, "s", "the length of the joint sweep")
