"""``synergy`` command line: parse, call the library, print. Each subcommand lives in its own
module with ``add_parser(subparsers)`` and ``run(args) -> int``.

Exit status: 0 done, 2 bad input (one line on stderr: ``synergy <cmd>: error: ...``, naming the
file or option, the value and what is accepted), 130 interrupted (Ctrl-C), 143 stopped by
SIGTERM, 129 by SIGHUP (128 + the signal's number, one line on stderr; the workers ended, no
partial output; a second signal stops at once: :mod:`toolkit.runtime.stop_signals`), 141 stdout
closed early (``synergy ... | head -1``; quiet).

Messages go out whatever the terminal's encoding: a character it cannot show (a non-ASCII or
undecodable file name under ``PYTHONIOENCODING=ascii`` or a C locale) is written as a backslash
escape, and an error line has its control characters escaped, so it stays one line."""

from __future__ import annotations

import argparse
import contextlib
import errno
import importlib
import os
import signal
import sys

from toolkit.cli.printing import one_line
from toolkit.errors import SynergyError
from toolkit.runtime.stop_signals import exit_status, set_label, signal_name, stop_on_signals

# Subcommand modules under toolkit.cli, in the order ``synergy --help`` lists them.
SUBCOMMANDS = ["urdf", "demo", "analyze", "replay", "codegen", "simulate", "preview", "plot", "counterfactual", "view",
               "verify", "calibrate", "report", "stats", "stream", "online"]

EXIT_INPUT = 2
EXIT_INTERRUPTED = 130
EXIT_STOPPED = frozenset({EXIT_INTERRUPTED, 128 + 15, 128 + 1})  # SIGINT, SIGTERM, SIGHUP
EXIT_PIPE = 141  # 128 + SIGPIPE, what a C tool killed by the closed pipe reports


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="synergy",
        description="Task-space synergies for upper-limb prostheses: subject models, replay of recorded "
        "VRProEP logs, analysis, simulation, previews and C code generation.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in SUBCOMMANDS:
        importlib.import_module(f"toolkit.cli.{name}").add_parser(sub)
    return parser


def os_error_message(exc: OSError) -> str:
    """One line for a file-system error: the path(s), then what went wrong in plain words."""
    reasons: dict[int | None, str] = {  # errno is None for an OSError raised without one
        errno.EACCES: "permission denied", errno.EPERM: "operation not permitted",
        errno.ENOENT: "no such file or folder", errno.ENOTDIR: "a file is in the way where a folder is needed",
        errno.EISDIR: "is a folder, expected a file", errno.ENOSPC: "no space left on the device",
        errno.EROFS: "read-only file system", errno.EEXIST: "exists",
        errno.ENAMETOOLONG: "file name too long", errno.ELOOP: "too many levels of symbolic links",
    }
    reason = reasons.get(exc.errno, (exc.strerror or str(exc)).lower())
    paths = [str(p) for p in (exc.filename, exc.filename2) if p is not None]
    return f"{' -> '.join(paths)}: {reason}" if paths else reason


def _quiet_broken_pipe() -> int:
    # Point stdout at /dev/null so the interpreter's final flush cannot raise again.
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
    return EXIT_PIPE


@contextlib.contextmanager
def _safe_streams():
    # stdout and stderr write what their encoding cannot (a file name's non-ASCII or surrogate-
    # escaped bytes) as backslash escapes instead of raising UnicodeEncodeError after the work.
    changed = []
    for stream in (sys.stdout, sys.stderr):
        errors = getattr(stream, "errors", None)
        if errors in ("strict", "surrogateescape") and hasattr(stream, "reconfigure"):
            try:
                stream.reconfigure(errors="backslashreplace")
            except (ValueError, OSError):  # closed, or a stream that cannot change now
                continue
            changed.append((stream, errors))
    try:
        yield
    finally:
        for stream, errors in changed:
            with contextlib.suppress(ValueError, OSError):
                stream.reconfigure(errors=errors)


def main(argv: list[str] | None = None) -> int:
    """Run ``synergy ARGV``; returns the exit status (module docstring)."""
    from toolkit.runtime.heap import as_program

    set_label("synergy")
    with _safe_streams(), stop_on_signals(program=argv is None), as_program(argv is None):
        code = _main(argv)
    if code in EXIT_STOPPED and argv is None:
        # The program itself (not a call from Python): the clean-up has run (workers ended,
        # staged outputs removed, cache saved); skip the interpreter's slow teardown of numpy,
        # pandas, matplotlib and pinocchio so that it returns at once.
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)
    return code


def _stopped(command: str, exc: KeyboardInterrupt) -> int:
    signum = getattr(exc, "signum", signal.SIGINT)
    what = "interrupted" if signum == signal.SIGINT else f"stopped by {signal_name(signum)}"
    print(f"synergy {command}: {what}", file=sys.stderr)
    return exit_status(signum)


def _main(argv: list[str] | None) -> int:
    from toolkit.runtime.executor import import_guard

    try:
        # Guarded while the subcommand modules (numpy...) and the option checks (casadi, for codegen's
        # --function) are imported: a Ctrl-C inside a C extension's initialisation would be an
        # ImportError, or swallowed by a library's guarded optional import; guarded, it interrupts.
        with import_guard():
            args = build_parser().parse_args(argv)
    except KeyboardInterrupt as exc:
        return exit_status(getattr(exc, "signum", signal.SIGINT))
    except SystemExit as exc:  # --help (0) or argparse's usage error (2), already printed
        return exc.code if isinstance(exc.code, int) else EXIT_INPUT
    set_label(f"synergy {args.command}")
    try:
        code = int(args.run(args) or 0)
        sys.stdout.flush()
        return code
    except SynergyError as exc:
        print(f"synergy {args.command}: error: {one_line(str(exc))}", file=sys.stderr)
        return EXIT_INPUT
    except BrokenPipeError:
        return _quiet_broken_pipe()
    except KeyboardInterrupt as exc:
        return _stopped(args.command, exc)
    except UnicodeDecodeError as exc:
        print(f"synergy {args.command}: error: a file is not UTF-8 text ({exc.reason} at byte {exc.start})",
              file=sys.stderr)
        return EXIT_INPUT
    except OSError as exc:
        print(f"synergy {args.command}: error: {one_line(os_error_message(exc))}", file=sys.stderr)
        return EXIT_INPUT


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
