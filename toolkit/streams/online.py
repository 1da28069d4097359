"""An elbow interface stepped on live LSL streams (``synergy online``), its reference published
as an LSL stream, the session recorded.

Inputs are read as :mod:`toolkit.recordings.replay` reads a log, channel by label
(:mod:`toolkit.streams.layout`): ``q_s = gUA + pi/2``, ``qd_s = -aDotUA`` (left arm:
``q_s = -(gUA + pi/2)``, ``qd_s = +aDotUA``), ``q_e = -qE``, sEMG ``emgA``/``emgB``, the button
``button > 0.5``. The interface steps once per sample of the pacing stream (the one carrying
``aDotUA``) with ``dt`` its nominal period (or the period its samples say they stand for, when a
log is published faster than real time); the other streams are aligned on its timestamps
(:mod:`toolkit.streams.inputs`). At each switch-on the reference starts from the measured elbow
(clamped to the elbow range), as in the replay, and so does the held reference at the first
sample; EP rounds as the platform did.

The output stream (``--out``, type ``ElbowReference``, stamped with the pacing sample's
timestamp) carries ``ref`` (rad, the log's sign: negative = flexion), ``enabled``, ``limited``,
``saturated`` and ``held``.

Safe by default: the elbow reference is *held* (not stepped; ``held`` = 1, one line on stderr
per episode, a count at the end) when

- the pacing stream sends nothing for ``timeout`` s (a held sample is published each
  ``timeout``), until samples return (before its first sample there is no reference: nothing
  is published);
- another input stream is not current (:class:`toolkit.streams.inputs.Input`) or was lost;
- a pacing timestamp is not after the last one (out of order, a clock set back), or runs ahead
  of the arrival times by more than ``timeout`` (a clock jump): reported, never integrated;
- a channel the interface reads is not finite, or the interface refuses the measurement.

A session-log row that a channel the interface does not read makes unwritable (not finite) is
left out of the log, and said. A missing button channel is said once; the interface then stays
off and the elbow held. The run ends when the pacing stream's outlet closes, after ``duration``
s, or on Ctrl-C/SIGTERM; then the session is written (nothing on an error).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from toolkit.arm.prosthesis import VRPROEP_ELBOW
from toolkit.arm.subject import Subject
from toolkit.errors import SynergyInputError
from toolkit.protocol import TARGETS
from toolkit.recordings.log_format import DT_TOLERANCE, PLATFORM_DT
from toolkit.streams import inputs as inputs_mod
from toolkit.streams import layout, lsl, session
from toolkit.synergy.interfaces import INTERFACES, EMGProportional, Measurement

MODALITY = {"ts": "TS", "js": "JS", "ep": "EP"}
OUTPUT_CHANNELS = ("ref", "enabled", "limited", "saturated", "held")
HALF_PI = 0.5 * math.pi


@dataclass
class Run:
    """What a run did: rows stepped (``t, qE, ref or None, enabled`` for ``--reference-out``),
    the recorded log columns, the held samples by cause, how it ended."""

    reference: list[tuple[float, float, float | None, bool]] = field(default_factory=list)
    recorded: dict[str, np.ndarray] = field(default_factory=dict)
    held: dict[str, int] = field(default_factory=dict)
    ended: str = ""
    loop_s: list[float] = field(default_factory=list)
    """Per stepped sample: from the pacing sample's pull to the output's push, s."""


class _Reporter:
    """One stderr line per episode of a fault (a kind reported again only after it cleared)."""

    def __init__(self, say: Callable[[str], None]) -> None:
        self.say = say
        self.active: set[str] = set()
        self.counts: dict[str, int] = {}

    def hold(self, kind: str, message: str) -> None:
        self.counts[kind] = self.counts.get(kind, 0) + 1
        if kind not in self.active:
            self.active.add(kind)
            self.say(message)

    def clear(self, kind: str, message: str | None = None) -> None:
        if kind in self.active:
            self.active.discard(kind)
            if message:
                self.say(message)


def make_interface(name: str, subject: Subject, dt: float):
    if name not in MODALITY:
        raise SynergyInputError(f"--interface: {name!r} is not one of {', '.join(MODALITY)}")
    if name == "ep":
        return EMGProportional(subject, VRPROEP_ELBOW, dt, quantize=True)
    return INTERFACES[name](subject, VRPROEP_ELBOW, dt)


def check_timeout(value, what: str = "--timeout") -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise SynergyInputError(f"{what}: expected a finite time > 0 s, got {value!r}")
    return float(value)


def run_online(interface: str, subject: Subject, patterns: Sequence[str], *, record: bool = True,
               duration: float | None = None, timeout: float = 0.2, wait: float = 10.0, target: str | None = None,
               out_name: str = "synergy-online", network: str = "machine",
               say: Callable[[str], None] = print, on_step: Callable[[float, float], None] | None = None) -> Run:
    """Follow the streams named by ``patterns`` (:func:`toolkit.streams.lsl.matches`) and step
    ``interface`` on them (module notes) until they end, ``duration`` s pass or Ctrl-C. With
    ``record`` the streams must carry every log column of the modality (``Run.recorded``).
    ``on_step(q_s, reference)`` (rad, toolkit convention) is called after each step, its output
    pushed (a viewer)."""
    timeout = check_timeout(timeout)
    if duration is not None:
        duration = check_timeout(duration, "--duration")
    if target is not None and target not in TARGETS:
        raise SynergyInputError(f"--target: {target!r} is not one of {', '.join(TARGETS)}")
    modality = MODALITY.get(interface)
    if modality is None:
        raise SynergyInputError(f"--interface: {interface!r} is not one of {', '.join(MODALITY)}")
    side = subject.trial_side(modality)
    pylsl = lsl.load(network)
    say(f"looking for LSL streams {', '.join(map(repr, patterns))} (up to {wait:g} s)")
    infos, seen = lsl.find(pylsl, patterns, wait)
    taken = [i for i in seen if i.name() == out_name]
    if taken:
        raise SynergyInputError(f"--out {out_name}: a stream of that name is already published "
                                f"({lsl.where(taken[0])}); stop it or choose another --out")
    if not infos:
        raise SynergyInputError(f"--in {' '.join(patterns)}: no LSL stream of that name or type appeared within "
                                f"{wait:g} s")
    ins = inputs_mod.open_inputs(pylsl, infos, network)
    where = inputs_mod.channel_map(ins)
    missing = [c for c in layout.REQUIRED[modality] if c not in where]
    if missing:
        raise SynergyInputError(f"--in {' '.join(patterns)}: no channel labelled {', '.join(missing)} on the streams "
                                f"found ({inputs_mod.describe_inputs(ins)}); the {interface} interface needs "
                                f"{', '.join(layout.REQUIRED[modality])}")
    columns = session.recorded_channels(modality) if record else ()
    missing = [c for c in columns if c not in where]
    if missing:
        raise SynergyInputError(f"-o: the session log of a {modality} trial needs channels {', '.join(missing)}, "
                                f"not on the streams found ({inputs_mod.describe_inputs(ins)})")
    if record and "loc" not in where and target is None:
        raise SynergyInputError("-o: no stream carries the target (channel loc); name it with --target")
    pace_index = where[layout.PACING][0]
    pace = ins[pace_index]
    if pace.rate <= 0:
        raise SynergyInputError(f"stream {pace.name!r}: irregular (nominal rate 0); the stream carrying "
                                f"{layout.PACING} paces the interface and needs a nominal rate")
    if layout.BUTTON not in where:
        say("no input stream has a 'button' channel: the interface stays off and the elbow held")
    assert pace.dt is not None
    lo, hi = PLATFORM_DT / DT_TOLERANCE, PLATFORM_DT * DT_TOLERANCE
    if record and not lo <= pace.dt <= hi:
        raise SynergyInputError(f"-o: stream {pace.name!r} steps every {pace.dt:.4g} s; a VRProEP session log needs "
                                f"the platform's step within {lo:.4g}..{hi:.4g} s (1/90 s); leave -o out")
    iface = make_interface(interface, subject, pace.dt)
    out_info = pylsl.StreamInfo(out_name, "ElbowReference", len(OUTPUT_CHANNELS), pace.rate, pylsl.cf_double64,
                                f"synergy-online-{out_name}")
    lsl.describe(out_info, OUTPUT_CHANNELS, ("rad", "", "", "", ""))
    outlet = pylsl.StreamOutlet(out_info, 0, 360)
    say(f"following {', '.join(i.name for i in ins)}; interface {interface}, dt {pace.dt:.6g} s, "
        f"at {pace.rate:g} Hz ({side} arm, subject {subject.name!r}); publishing {out_name}")
    loop = _Loop(iface, ins, pace_index, where, side, columns, target, timeout, _Reporter(say), pylsl, outlet)
    loop.on_step = on_step
    cpu = time.process_time()
    run = loop.follow(duration)
    cpu = time.process_time() - cpu
    span = np.percentile(run.loop_s, [50, 99]) * 1e6 if run.loop_s else None
    say(f"{run.ended}: {len(run.reference)} samples stepped"
        + (f" ({cpu / len(run.reference) * 1e6:.0f} us of CPU each; pull to push {span[0]:.0f} us median, "
           f"{span[1]:.0f} us p99)" if span is not None else "")
        + "".join(f"; held {n} ({kind})" for kind, n in sorted(run.held.items())))
    return run


class _Loop:
    def __init__(self, iface, ins, pace_index, where, side, columns, target, timeout, reporter, pylsl, outlet):
        self.iface, self.ins, self.pace = iface, ins, ins[pace_index]
        self.others = [inp for k, inp in enumerate(ins) if k != pace_index]
        self.where, self.columns, self.timeout, self.rep = where, columns, timeout, reporter
        self._recorded = [(ins[where[c][0]], where[c][1]) for c in columns]
        self.sign = -1.0 if side == "left" else 1.0
        self.target_loc = float(TARGETS.index(target)) if target is not None else None
        self.pylsl, self.outlet = pylsl, outlet
        self.lo, self.hi = iface.prosthesis.elbow_min, iface.prosthesis.elbow_max
        self.run = Run()
        self.rows: list[list[float]] = []
        self.pressed = False
        self.t0: float | None = None
        self.on_step: Callable[[float, float], None] | None = None

    def _value(self, label: str) -> float:
        i, k = self.where[label]
        latest = self.ins[i].latest
        return 0.0 if latest is None else latest[k]  # None: an event stream not yet heard (checked)

    def _publish(self, stamp: float, held: bool) -> None:
        i = self.iface
        self.outlet.push_sample([-i.reference, float(i.enabled), float(i.limited), float(i.saturated), float(held)],
                                stamp)

    def _hold(self, kind: str, message: str, stamp: float) -> None:
        self.rep.hold(kind, message)
        self._publish(stamp, True)

    def follow(self, duration: float | None) -> Run:
        clock, lost_error = self.pylsl.local_clock, lsl.lost_error(self.pylsl)
        pace, timeout, rep = self.pace, self.timeout, self.rep
        end = clock() + duration if duration is not None else math.inf
        last_ts, last_arrival, silent_since = -math.inf, clock(), clock()
        tol = 0.5 / pace.rate
        try:
            while True:
                now = clock()
                if now >= end:
                    self.run.ended = f"stopped after --duration {duration:g} s"
                    break
                try:
                    sample, ts = pace.inlet.pull_sample(timeout=min(timeout, end - now))
                except lost_error:
                    self.run.ended = f"stream {pace.name!r} ended"
                    break
                now = clock()
                if sample is None:
                    if self.t0 is None and now - silent_since >= timeout:
                        rep.hold("waiting", f"stream {pace.name!r}: connected, no sample yet; waiting")
                        rep.counts.pop("waiting")  # nothing held: no reference yet
                    elif now - silent_since >= timeout:
                        silent_since = now
                        self._hold("stale", f"stream {pace.name!r}: no sample for {timeout:g} s; elbow held at "
                                   f"{math.degrees(-self.iface.reference):.1f} deg (qE) until samples return", now)
                    continue
                if "stale" in rep.active:
                    rep.clear("stale", f"stream {pace.name!r}: samples again after {now - last_arrival:.2f} s; "
                              "resuming")
                silent_since = now
                if ts <= last_ts:
                    self._hold("out of order", f"stream {pace.name!r}: timestamp {ts:.6f} is not after the last one "
                               f"({last_ts:.6f}): out of order or the clock was set back; not integrated, elbow held",
                               now)
                    continue
                if ts - last_ts - (now - last_arrival) > timeout and last_ts > -math.inf:
                    self.rep.hold("clock jump", f"stream {pace.name!r}: timestamps jumped {ts - last_ts:.3f} s ahead "
                                  f"in {now - last_arrival:.3f} s; not integrated, elbow held")
                    last_ts, last_arrival = ts, now
                    self._publish(ts, True)
                    continue
                rep.clear("out of order")
                rep.clear("clock jump")
                last_ts, last_arrival = ts, now
                pace.latest, pace.latest_ts = sample, ts
                self._step(ts, tol, now, clock, lost_error)
        except KeyboardInterrupt:
            self.run.ended = "interrupted"
        self.run.held = dict(rep.counts)
        if self.rows and self.columns:
            data = np.array(self.rows, dtype=float)
            names = ["t", "loc", "enable", *self.columns]
            self.run.recorded = {name: data[:, k].copy() for k, name in enumerate(names)}
        return self.run

    def _step(self, ts: float, tol: float, pulled: float, clock, lost_error) -> None:
        deadline = pulled + self.timeout
        for inp in self.others:
            inp.advance(ts, tol, deadline, clock, lost_error)
            if not inp.current(ts, self.timeout) and not (inp.rate <= 0 and inp.labels == [layout.BUTTON]):
                why = "lost" if inp.lost else f"no sample within {self.timeout:g} s of {ts:.3f}"
                self._hold(f"stream {inp.name}", f"stream {inp.name!r}: {why}; elbow held", ts)
                return
            self.rep.clear(f"stream {inp.name}", f"stream {inp.name!r}: current again; resuming")
        iface, value = self.iface, self._value
        g, adot, qe = value("gUA"), value("aDotUA"), value("qE")
        emg_a, emg_b = (value("emgA"), value("emgB")) if "emgA" in self.where else (0.0, 0.0)
        pressed = value(layout.BUTTON) > 0.5 if layout.BUTTON in self.where else False
        bad = [n for n, v in (("gUA", g), ("aDotUA", adot), ("qE", qe), ("emgA", emg_a), ("emgB", emg_b))
               if not math.isfinite(v)]
        if bad:
            self._hold("not finite", f"sample at {ts:.3f}: {', '.join(bad)} not finite; not integrated, elbow held", ts)
            return
        self.rep.clear("not finite")
        m = _measurement(pressed, self.sign * (g + HALF_PI), -self.sign * adot, -qe, emg_a, emg_b)
        before = iface.reference
        was_on = iface.enabled
        try:
            if self.t0 is None:
                iface.set_reference(min(max(m.q_e, self.lo), self.hi))  # held where the elbow is
            if pressed and not self.pressed and not iface.enabled:
                iface.set_reference(min(max(m.q_e, self.lo), self.hi))
            iface.step(m)
        except SynergyInputError as exc:
            iface.reference = before
            self._hold("refused", f"sample at {ts:.3f}: {exc}; not integrated, elbow held", ts)
            return
        self.rep.clear("refused")
        self.pressed = pressed
        self._publish(ts, False)
        self.run.loop_s.append(clock() - pulled)
        on = iface.enabled
        if self.t0 is None:
            self.t0 = ts
        t = value("t") if "t" in self.where else ts - self.t0
        self.run.reference.append((t, qe, -iface.reference if on else None, on))
        if self.on_step is not None:
            self.on_step(m.q_s, iface.reference)
        if self.columns:
            self._record(t, value("loc") if "loc" in self.where else self.target_loc, was_on)

    def _record(self, t: float, loc, was_on: bool) -> None:
        """One session-log row (``enable`` lags the interface by one step, as the platform logged
        it); a row the log cannot hold (a channel not finite, ``loc`` not a target index) is left
        out of the log, and said."""
        row = [t, loc, float(was_on), *[inp.latest[k] for inp, k in self._recorded]]
        bad = [name for name, v in zip(("t", "loc", "enable", *self.columns), row, strict=True) if not math.isfinite(v)]
        if bad or loc not in (0.0, 1.0, 2.0, 3.0):
            what = f"{', '.join(bad)} not finite" if bad else f"loc {loc!r} is not a target index 0..3"
            self.rep.hold("not recorded", f"sample at {t:.3f}: {what}; stepped, but left out of the session log")
            return
        self.rep.clear("not recorded")
        self.rows.append(row)


def _measurement(button: bool, q_s: float, qd_s: float, q_e: float, emg_a: float, emg_b: float) -> Measurement:
    """A measurement without the constructor's checks (the interface's ``step`` checks what it
    reads), so that a value only EP reads cannot stop TS."""
    m = Measurement()
    m.button, m.q_s, m.qd_s, m.q_e, m.emg_a, m.emg_b = button, q_s, qd_s, q_e, emg_a, emg_b
    return m


def reference_csv(run: Run) -> str:
    """``t, qE, ref, enabled`` as ``synergy replay -o`` writes them (ref empty while off)."""
    rows = "".join(f"{t!r},{q!r},{'' if r is None else repr(r)},{e}\n" for t, q, r, e in run.reference)
    return "t,qE,ref,enabled\n" + rows
