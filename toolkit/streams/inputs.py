"""Input streams of ``synergy online``, opened and aligned on the pacing stream's timestamps.

Each stream's channels are found by label (:mod:`toolkit.streams.layout` names them); a label on
two streams is refused. For a pacing sample stamped ``ts``, every other stream gives its latest
sample stamped at or before ``ts`` (within half a pacing period, the tolerance of clocks that
agree); a regular stream whose next sample is due by then is waited for, up to the loop's
timeout after the pacing sample arrived, so that streams published together are read together.
A stream that is not caught up then is *behind*: it is not waited for again until it has caught
up, so one stalled stream cannot slow the loop. A regular stream is *current* at ``ts`` while its
latest sample is at most ``timeout`` s older; an irregular one (an event stream, rate 0) once it
has sent a sample.
"""

from __future__ import annotations

import math

from toolkit.errors import SynergyInputError
from toolkit.streams import lsl


class Input:
    """One input stream (module notes): its inlet, channel ``labels``, nominal ``rate`` (Hz,
    0 irregular), the period ``dt`` its samples stand for (:func:`toolkit.streams.lsl.sample_period`,
    else ``1/rate``), the ``latest`` sample and its timestamp, one sample read ahead."""

    def __init__(self, inlet, info, labels: list[str]) -> None:
        self.inlet = inlet
        self.name = info.name()
        self.rate = float(info.nominal_srate())
        self.labels = labels
        self.dt = lsl.sample_period(info) or (1.0 / self.rate if self.rate > 0 else None)
        self.latest: list[float] | None = None
        self.latest_ts = -math.inf
        self._ahead: tuple[list[float], float] | None = None
        self.behind = False
        self.lost = False

    def advance(self, ts: float, tol: float, deadline: float, clock, lost_error) -> None:
        """Take the samples stamped up to ``ts + tol``, waiting until ``deadline`` (``clock``
        time) for one that is due (module notes)."""
        while True:
            if self._ahead is None:
                if self.lost:
                    return
                due = self.rate > 0 and self.latest_ts + 1.0 / self.rate <= ts + tol
                wait = max(0.0, deadline - clock()) if due and not self.behind else 0.0
                try:
                    sample, stamp = self.inlet.pull_sample(timeout=wait)
                except lost_error:
                    self.lost = True
                    return
                if sample is None:
                    self.behind = due
                    return
                self._ahead = (sample, stamp)
            sample, stamp = self._ahead
            if stamp > ts + tol:
                self.behind = False
                return
            self.latest, self.latest_ts, self._ahead = sample, stamp, None

    def current(self, ts: float, timeout: float) -> bool:
        if self.latest is None:
            return False
        return self.rate <= 0 or ts - self.latest_ts <= timeout


def open_inlet(pylsl, info, network: str, timeout: float = 5.0):
    """``(inlet, full info)`` of the resolved stream ``info``, connected (``recover=False``: a
    stream whose outlet closes is lost, which ends a session when it is an input; with
    ``network="lab"`` timestamps are mapped onto this machine's clock)."""
    flags = pylsl.proc_clocksync if network == "lab" else 0
    inlet = pylsl.StreamInlet(info, max_buflen=360, max_chunklen=1, recover=False, processing_flags=flags)
    try:
        full = inlet.info(timeout)
        inlet.open_stream(timeout)
    except (TimeoutError, RuntimeError) as exc:  # pylsl's timeout and lost-stream errors
        raise SynergyInputError(f"stream {info.name()!r} ({lsl.where(info)}): cannot connect within "
                                f"{timeout:g} s ({exc}); is its outlet still running?") from None
    return inlet, full


def open_inputs(pylsl, infos, network: str, timeout: float = 5.0) -> list[Input]:
    """An :class:`Input` per resolved stream (:func:`open_inlet`)."""
    inputs = []
    for info in infos:
        inlet, full = open_inlet(pylsl, info, network, timeout)
        inputs.append(Input(inlet, full, lsl.labels(full)))
    return inputs


def channel_map(inputs: list[Input]) -> dict[str, tuple[int, int]]:
    """``label -> (input index, channel index)``; a label on two streams is refused."""
    where: dict[str, tuple[int, int]] = {}
    for i, inp in enumerate(inputs):
        for k, label in enumerate(inp.labels):
            if not label:
                continue
            if label in where:
                other = inputs[where[label][0]].name
                raise SynergyInputError(f"channel {label!r} is on two input streams, {other!r} and {inp.name!r}; "
                                        "name the streams to follow with --in so that each channel comes once")
            where[label] = (i, k)
    return where


def describe_inputs(inputs: list[Input]) -> str:
    return "; ".join(f"{inp.name} ({len(inp.labels)} channels: {', '.join(l or '?' for l in inp.labels[:6])}"
                     f"{', ...' if len(inp.labels) > 6 else ''})" for inp in inputs)
