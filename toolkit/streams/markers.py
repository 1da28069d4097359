"""Trial markers: an LSL marker stream that says where each trial of an online session begins and
ends, so that ``synergy online --markers NAME`` writes one VRProEP log per marked trial.

A marker stream has one channel of strings or integers (any rate; LSL's own marker streams are
irregular, type ``Markers``), stamped on the pacing stream's clock. Its samples:

- ``trial_start``, or ``trial_start <target>`` with the target a name (``close``, ``mid``,
  ``far``, ``high``) or its index (0..3): a trial begins with the first pacing sample stamped at or
  after it;
- ``trial_end``: the trial ends with the last pacing sample stamped at or before it;
- integer codes, as EEG trigger boxes send them: ``1`` = ``trial_start``, ``2`` = ``trial_end``,
  ``10 + i`` = ``trial_start`` at target ``i`` (10 close .. 13 high).

Stamps match within half a pacing period (clocks that agree). A ``trial_start`` while a trial is
open ends that trial just before it; a ``trial_end`` with no trial open is said and ignored; a
trial still open when the run ends ends with the run. Any other sample is refused
(``SynergyInputError``: the run ends, nothing is written). A trial's target is its marker's, else
the ``loc`` channel's, else ``--target``. Samples outside every trial are stepped and published
but left out of the session.

Markers are read without waiting, once per pass of the online loop, and drained when the run
ends; they never touch the interface, so a marker that arrives after its samples still counts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from toolkit.errors import SynergyInputError
from toolkit.protocol import TARGETS

START, END = "trial_start", "trial_end"
CODES: dict[int, tuple[str, int | None]] = {1: (START, None), 2: (END, None),
                                            **{10 + i: (START, i) for i in range(len(TARGETS))}}
"""Integer markers: the event and target each code stands for."""
TYPE = "Markers"
"""LSL's stream type of marker streams (LabRecorder, LSL apps); ``synergy stream`` publishes ``N-markers`` so."""
ACCEPTED = (f"{START} [{'|'.join(TARGETS)}|0..{len(TARGETS) - 1}], {END}, or the codes "
            f"{', '.join(map(str, CODES))}")


def is_marker_stream(info, pylsl) -> bool:
    """A stream of LSL type ``Markers`` or of strings: never an input of the interface."""
    return info.type() == TYPE or info.channel_format() == pylsl.cf_string


def parse(value, stamp: float, where: str) -> tuple[str, int | None]:
    """``(event, target index or None)`` of one marker sample (module notes); ``SynergyInputError``
    naming ``where``, the sample and what is accepted for anything else."""
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    event: tuple[str, int | None] | None = None
    if isinstance(value, str):
        words = value.split()
        if len(words) == 1 and words[0] in (START, END):
            event = (words[0], None)
        elif len(words) == 2 and words[0] == START:
            target = words[1]
            if target in TARGETS:
                event = (START, TARGETS.index(target))
            elif target.isdigit() and int(target) < len(TARGETS):
                event = (START, int(target))
    elif isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) \
            and value == int(value):
        event = CODES.get(int(value))
    if event is None:
        raise SynergyInputError(f"{where}: marker {value!r} at {stamp:.3f} is not one of {ACCEPTED}")
    return event


@dataclass
class Trial:
    """One marked trial: its ``start`` stamp, ``end`` stamp (None: closed by the next start or the
    run's end), target index, and whether a later ``trial_start`` closed it."""

    start: float
    target: int | None
    end: float | None = None
    cut: bool = False


class Markers:
    """The marker inlet of a run (``inlet`` of stream ``name``): :meth:`poll` reads what arrived,
    checks it and keeps the trials; :meth:`pieces` cuts the recorded samples into them.
    ``need_target``: no ``loc`` channel and no ``--target``, so every ``trial_start`` must name one."""

    def __init__(self, inlet, name: str, need_target: bool, say) -> None:
        self.inlet, self.name, self.need_target, self.say = inlet, name, need_target, say
        self.trials: list[Trial] = []
        self.lost = False

    def poll(self, lost_error, last: bool = False) -> None:
        """Take every marker buffered now (no wait); ``last``: the run has ended (the marker
        stream closing then is its normal end)."""
        while not self.lost:
            try:
                sample, stamp = self.inlet.pull_sample(timeout=0.0)
            except lost_error:
                self.lost = True
                if not last:
                    self.say(f"marker stream {self.name!r}: lost; no later marker is read")
                return
            if sample is None:
                return
            self.add(sample[0], stamp)

    def add(self, value, stamp: float) -> None:
        event, target = parse(value, stamp, f"marker stream {self.name!r}")
        open_ = self.trials[-1] if self.trials and self.trials[-1].end is None and not self.trials[-1].cut else None
        if event == END:
            if open_ is None:
                self.say(f"marker stream {self.name!r}: {END} at {stamp:.3f} with no trial open; ignored")
            else:
                open_.end = stamp
            return
        if target is None and self.need_target:
            raise SynergyInputError(f"marker stream {self.name!r}: marker {START!r} at {stamp:.3f} names no target "
                                    f"and no stream carries loc; send '{START} <target>' or pass --target")
        if open_ is not None:
            open_.cut = True
            self.say(f"marker stream {self.name!r}: {START} at {stamp:.3f} while the trial from {open_.start:.3f} is "
                     "open; that trial ends before it")
        self.trials.append(Trial(stamp, target))

    def pieces(self, stamps: np.ndarray, tol: float) -> list[tuple[slice, int | None]]:
        """``(rows, target)`` of each marked trial that holds a sample: the recorded samples'
        ``stamps`` (increasing) within its markers, ``tol`` s either side (module notes)."""
        out: list[tuple[slice, int | None]] = []
        trials = sorted(self.trials, key=lambda tr: tr.start)
        floor = 0
        for k, tr in enumerate(trials):
            a = max(int(np.searchsorted(stamps, tr.start - tol, "left")), floor)
            if tr.end is not None:
                b = int(np.searchsorted(stamps, tr.end + tol, "right"))
            elif k + 1 < len(trials):
                b = int(np.searchsorted(stamps, trials[k + 1].start - tol, "left"))
            else:
                b = stamps.shape[0]
            if b <= a:
                self.say(f"marker stream {self.name!r}: the trial marked at {tr.start:.3f} holds no recorded sample; "
                         "no log for it")
                continue
            out.append((slice(a, b), tr.target))
            floor = b
        return out
