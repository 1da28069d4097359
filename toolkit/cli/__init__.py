"""``synergy`` command line: parse, call the library, print. Each subcommand lives in its own
module with ``add_parser(subparsers)`` and ``run(args) -> int``.

Exit status: 0 done, 2 bad input (one line on stderr: ``synergy <cmd>: error: ...``, naming the
file or option, the value and what is accepted), 130 interrupted (Ctrl-C; no partial output),
141 stdout closed early (``synergy ... | head -1``; quiet)."""

from __future__ import annotations

import argparse
import errno
import importlib
import os
import signal
import sys
import threading

from toolkit.errors import SynergyError

# Subcommand modules under toolkit.cli, in the order ``synergy --help`` lists them.
SUBCOMMANDS = ["urdf", "demo", "analyze", "replay", "codegen", "simulate", "preview", "plot", "counterfactual", "view",
               "verify", "calibrate", "report", "stats", "stream", "online"]

EXIT_INPUT = 2
EXIT_INTERRUPTED = 130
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


def _on_interrupt(signum, frame) -> None:
    # The first Ctrl-C interrupts; later ones are ignored so that the clean-up it starts (ending
    # pool workers, saving the cache, removing staged outputs) runs to the end.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    """Run ``synergy ARGV``; returns the exit status (module docstring)."""
    from toolkit.runtime.heap import as_program

    in_main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, _on_interrupt) if in_main else None
    try:
        with as_program(argv is None):
            code = _main(argv)
    finally:
        if in_main:
            signal.signal(signal.SIGINT, previous)
    if code == EXIT_INTERRUPTED and argv is None:
        # The program itself (not a call from Python): the clean-up has run (workers ended,
        # staged outputs removed, cache saved); skip the interpreter's slow teardown of numpy,
        # pandas, matplotlib and pinocchio so Ctrl-C returns at once.
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)
    return code


def _main(argv: list[str] | None) -> int:
    from toolkit.runtime.executor import sigint_held

    try:
        # Held while the subcommand modules (numpy...) and the option checks (casadi, for codegen's
        # --function) are imported: a Ctrl-C inside a C extension's initialisation would be an
        # ImportError, or swallowed by a library's guarded optional import; held, it interrupts here.
        with sigint_held():
            args = build_parser().parse_args(argv)
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    except SystemExit as exc:  # --help (0) or argparse's usage error (2), already printed
        return exc.code if isinstance(exc.code, int) else EXIT_INPUT
    try:
        code = int(args.run(args) or 0)
        sys.stdout.flush()
        return code
    except SynergyError as exc:
        print(f"synergy {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except BrokenPipeError:
        return _quiet_broken_pipe()
    except KeyboardInterrupt:
        print(f"synergy {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except UnicodeDecodeError as exc:
        print(f"synergy {args.command}: error: a file is not UTF-8 text ({exc.reason} at byte {exc.start})",
              file=sys.stderr)
        return EXIT_INPUT
    except OSError as exc:
        print(f"synergy {args.command}: error: {os_error_message(exc)}", file=sys.stderr)
        return EXIT_INPUT


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
