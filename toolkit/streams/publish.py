"""Recorded logs published as live LSL streams (``synergy stream``): a lab's sensors simulated.

:func:`publish` creates the streams of :mod:`toolkit.streams.layout` once, waits for a consumer
on each (up to ``wait`` s, then publishes anyway), and pushes every sample of each trial in turn
at ``speed`` times the log's rate (the streams' nominal rate; ``desc/synergy/dt`` says the
samples' own period, 1/90 s, which ``synergy online`` steps with). Each stream's sample of one
row is stamped with the same LSL timestamp (the row's scheduled time on ``pylsl.local_clock``),
the pacing stream's last. The trials follow each other without a gap; a consumer sees the next
trial begin where ``t`` starts again. When the last trial ends the streams linger ``linger`` s,
so that a consumer drains its buffers, and close (the pacing stream first): that is the end a
consumer sees.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

from toolkit.errors import LogFormatError, SynergyInputError
from toolkit.recordings.trial import Trial
from toolkit.streams import layout, lsl


def check_speed(speed) -> float:
    if isinstance(speed, bool) or not isinstance(speed, (int, float)) or not math.isfinite(speed) or speed <= 0:
        raise SynergyInputError(f"--speed: expected a finite factor > 0, got {speed!r}")
    return float(speed)


def publish(trials: Sequence[Trial], name: str, speed: float = 1.0, wait: float = 10.0, linger: float = 1.0,
            network: str = "machine", say: Callable[[str], None] = print) -> int:
    """Publish ``trials`` (one modality, prosthetic) on streams named ``name-<suffix>``; returns
    the number of rows pushed. Refuses a name that streams on the network already use."""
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
    plan = layout.streams(modality)
    outlets = []
    for suffix, kind, channels in plan:
        info = pylsl.StreamInfo(f"{name}-{suffix}", kind, len(channels), layout.RATE * speed, pylsl.cf_double64,
                                f"synergy-stream-{name}-{suffix}")
        lsl.describe(info, channels, [layout.unit(c) for c in channels])
        info.desc().append_child("synergy").append_child_value("dt", repr(1.0 / layout.RATE))
        outlets.append(pylsl.StreamOutlet(info, 0, 360))
    try:
        say(f"publishing {len(trials)} {modality} trial(s) on {', '.join(f'{name}-{s}' for s, _, _ in plan)} "
            f"at {layout.RATE * speed:g} Hz; waiting up to {wait:g} s for consumers")
        end = time.monotonic() + wait
        while not all(o.have_consumers() for o in outlets) and time.monotonic() < end:
            time.sleep(0.01)
        rows = 0
        period = 1.0 / (layout.RATE * speed)
        start = pylsl.local_clock() + 0.01
        for trial in trials:
            cols = layout.columns(trial)
            blocks = [list(zip(*(cols[c].tolist() for c in channels), strict=True)) for _, _, channels in plan]
            for k in range(trial.n):
                stamp = start + rows * period
                delay = stamp - pylsl.local_clock()
                if delay > 0:
                    time.sleep(delay)
                for outlet, block in zip(outlets, blocks, strict=True):
                    outlet.push_sample(block[k], stamp)
                rows += 1
        time.sleep(linger)
    finally:
        while outlets:
            outlets.pop()  # destroyed in turn, the pacing stream (last) first
    return rows
