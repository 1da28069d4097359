"""Recorded logs published as live LSL streams (``synergy stream``): a lab's sensors simulated.

:func:`publish` creates the streams of :mod:`toolkit.streams.layout` once, the marker stream
first, waits for a consumer on each data stream (up to ``wait`` s, then publishes anyway), and
pushes every sample of each trial in turn at ``speed`` times the log's rate (the streams' nominal
rate; ``desc/synergy/dt`` says the samples' own period, 1/90 s, which ``synergy online`` steps
with). Each stream's sample of one row is stamped with the same LSL timestamp (the row's scheduled
time on ``pylsl.local_clock``), the pacing stream's last. The marker stream says
``trial_start <target>`` stamped at each trial's first row and ``trial_end`` at its last
(:mod:`toolkit.streams.markers`).

Trials follow each other without a gap, each log's button as :func:`toolkit.streams.layout.button`
implies it (the interface off before its first row). Where a trial leaves the interface on, two
rows between it and the next switch it off: its last row again, one period later each, with the
button pressed, then released, outside both trials' markers (without markers a consumer sees them
as two more rows of that trial, which ends where ``t`` starts again). When the last trial ends the
streams linger ``linger`` s, so that a consumer drains its buffers, and close (the pacing stream
first, the marker stream last): that is the end a consumer sees.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

import numpy as np

from toolkit.errors import LogFormatError, SynergyInputError
from toolkit.recordings.log_format import PLATFORM_DT
from toolkit.recordings.trial import Trial
from toolkit.streams import layout, lsl, markers


def check_speed(speed) -> float:
    if isinstance(speed, bool) or not isinstance(speed, (int, float)) or not math.isfinite(speed) or speed <= 0:
        raise SynergyInputError(f"--speed: expected a finite factor > 0, got {speed!r}")
    return float(speed)


def _rows(cols: dict[str, np.ndarray], plan) -> list[list[tuple[float, ...]]]:
    """Per stream of ``plan``, its samples (one tuple of channel values per row)."""
    return [list(zip(*(cols[c].tolist() for c in channels), strict=True)) for _, _, channels in plan]


def _switch_off(cols: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The two rows that switch the interface off after a trial (module notes)."""
    out = {c: np.repeat(v[-1:], 2) for c, v in cols.items()}
    out["t"] = cols["t"][-1] + PLATFORM_DT * np.array([1.0, 2.0])
    out[layout.BUTTON] = np.array([1.0, 0.0])
    return out


def publish(trials: Sequence[Trial], name: str, speed: float = 1.0, wait: float = 10.0, linger: float = 1.0,
            network: str = "machine", say: Callable[[str], None] = print,
            joints: Sequence[dict[str, np.ndarray]] | None = None) -> int:
    """Publish ``trials`` (one modality, prosthetic) on streams named ``name-<suffix>``, with
    ``joints`` (per trial, :func:`toolkit.streams.layout.joint_columns`) on the motion stream;
    returns the number of rows pushed. Refuses a name that streams on the network already use."""
    speed = check_speed(speed)
    if not trials:
        raise SynergyInputError("no trials to publish")
    modality = trials[0].modality
    for trial in trials:
        if trial.modality != modality or not trial.is_prosthetic:
            raise LogFormatError(f"{trial.source}: a {trial.modality} trial; synergy stream publishes the prosthetic "
                                 f"trials (EP, TS, JS) of one modality, here {modality}")
    if not name or any(c.isspace() for c in name):
        raise SynergyInputError(f"--name: expected a stream name without spaces, got {name!r}")
    pylsl = lsl.load(network)
    taken = [i for i in lsl.resolve_all(pylsl) if i.name() == name or i.name().startswith(name + "-")]
    if taken:
        raise SynergyInputError(f"--name {name}: stream {taken[0].name()!r} ({lsl.where(taken[0])}) is already "
                                "published; stop it or choose another name")
    plan = layout.streams(modality, tuple(joints[0]) if joints else ())
    marks = pylsl.StreamInfo(f"{name}-{layout.MARKERS}", markers.TYPE, 1, pylsl.IRREGULAR_RATE, pylsl.cf_string,
                             f"synergy-stream-{name}-{layout.MARKERS}")
    lsl.describe(marks, ("marker",), ("",))
    kept = [pylsl.StreamOutlet(marks)]  # the marker outlet, closed last
    outlets = []
    for suffix, kind, channels in plan:
        info = pylsl.StreamInfo(f"{name}-{suffix}", kind, len(channels), layout.RATE * speed, pylsl.cf_double64,
                                f"synergy-stream-{name}-{suffix}")
        lsl.describe(info, channels, [layout.unit(c) for c in channels])
        info.desc().append_child("synergy").append_child_value("dt", repr(1.0 / layout.RATE))
        outlets.append(pylsl.StreamOutlet(info, 0, 360))
    try:
        say(f"publishing {len(trials)} {modality} trial(s) on {', '.join(f'{name}-{s}' for s, _, _ in plan)} "
            f"at {layout.RATE * speed:g} Hz, trials marked on {name}-{layout.MARKERS}; waiting up to {wait:g} s "
            "for consumers")
        end = time.monotonic() + wait
        while not all(o.have_consumers() for o in outlets) and time.monotonic() < end:
            time.sleep(0.01)
        rows = 0
        period = 1.0 / (layout.RATE * speed)
        start = pylsl.local_clock() + 0.01

        def push(blocks, n: int, first: str | None = None, last: str | None = None) -> None:
            nonlocal rows
            for k in range(n):
                stamp = start + rows * period
                delay = stamp - pylsl.local_clock()
                if delay > 0:
                    time.sleep(delay)
                if k == 0 and first is not None:
                    kept[0].push_sample([first], stamp)
                for outlet, block in zip(outlets, blocks, strict=True):
                    outlet.push_sample(block[k], stamp)
                if k == n - 1 and last is not None:
                    kept[0].push_sample([last], stamp)
                rows += 1

        on = False  # the interface, as the button left it
        for k, trial in enumerate(trials):
            cols = layout.columns(trial) | (joints[k] if joints else {})
            push(_rows(cols, plan), trial.n, f"{markers.START} {trial.target}", markers.END)
            on ^= bool(int(np.sum(cols[layout.BUTTON])) % 2)
            if on and k + 1 < len(trials):
                push(_rows(_switch_off(cols), plan), 2)
                on = False
        time.sleep(linger)
    finally:
        while outlets:
            outlets.pop()  # destroyed in turn, the pacing stream (last) first
        kept.clear()
    return rows
