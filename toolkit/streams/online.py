"""An elbow interface stepped on live LSL streams (``synergy online``), its reference published
as an LSL stream, the session recorded.

The interface (:mod:`toolkit.streams.drive`: TS, JS, EP; :mod:`toolkit.streams.general`: the
general synergy) reads its channels by label and steps once per sample of the pacing stream with
``dt`` its nominal period (or the period its samples say they stand for, when a log is published
faster than real time); the other streams are aligned on its timestamps
(:mod:`toolkit.streams.inputs`). Marker streams (LSL type ``Markers`` or string samples) are never
inputs; ``markers`` names one that marks the trials of the session (:mod:`toolkit.streams.markers`).

The output stream (``--out``, type ``ElbowReference``, stamped with the pacing sample's
timestamp) carries ``ref`` (rad, the log's sign: negative = flexion), ``enabled``, ``limited``,
``saturated`` and ``held``. It is pushed as soon as the step is done; the bookkeeping of the
sample (the session row, markers, the viewer) follows the push. Python's garbage collector
leaves the objects made during set-up alone while the loop runs (``gc.freeze``): a full
collection of the toolkit's imports costs milliseconds.

Safe by default: the elbow reference is *held* (not stepped; ``held`` = 1, one line on stderr
per episode, a count at the end) when

- the pacing stream sends nothing for ``timeout`` s (a held sample is published each
  ``timeout``), until samples return (before its first sample there is no reference: nothing
  is published);
- another input stream is not current (:class:`toolkit.streams.inputs.Input`) or was lost;
- a pacing timestamp is not after the last one (out of order, a clock set back), or is more than
  ``timeout`` ahead of this machine's clock (the sender's clock jumped; with ``network="lab"``
  liblsl maps the other machines' stamps onto this clock): reported, never integrated;
- a channel the interface reads is not finite, or the interface refuses the measurement.

A session-log row that a channel the interface does not read makes unwritable (not finite) is
left out of the log, and said. A missing button channel is said once; the interface then stays
off and the elbow held. The run ends when the pacing stream's outlet closes, after ``duration``
s, or on Ctrl-C/SIGTERM; then the session is written (nothing on an error).
"""

from __future__ import annotations

import contextlib
import gc
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from toolkit.arm.model import ArmModel
from toolkit.arm.subject import Subject
from toolkit.errors import SynergyInputError
from toolkit.protocol import TARGETS
from toolkit.recordings.log_format import DT_TOLERANCE, PLATFORM_DT
from toolkit.streams import inputs as inputs_mod
from toolkit.streams import layout, lsl, session
from toolkit.streams import markers as markers_mod
from toolkit.streams.drive import INTERFACE_NAMES, MODALITY, Drive, make_drive, pacing_channel

OUTPUT_CHANNELS = ("ref", "enabled", "limited", "saturated", "held")


@dataclass
class Run:
    """What a run did: rows stepped (``t, qE, ref or None, enabled`` for ``--reference-out``),
    the recorded log columns and, with markers, the rows of each marked trial; the held samples
    by cause, how it ended."""

    reference: list[tuple[float, float, float | None, bool]] = field(default_factory=list)
    recorded: dict[str, np.ndarray] = field(default_factory=dict)
    pieces: list[slice] | None = None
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


def check_timeout(value, what: str = "--timeout") -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise SynergyInputError(f"{what}: expected a finite time > 0 s, got {value!r}")
    return float(value)


def _marker_stream(pylsl, name: str, seen: list):
    """The one marker stream ``name`` names among the streams ``seen`` (its name, or a name prefix
    or type among marker streams)."""
    hits = [i for i in seen if lsl.matches(i, name) and (i.name() == name or markers_mod.is_marker_stream(i, pylsl))]
    lsl.refuse_duplicates(hits)
    if not hits:
        names = ", ".join(sorted(i.name() for i in seen)) or "none"
        raise SynergyInputError(f"--markers {name}: no marker stream of that name or type (LSL type "
                                f"{markers_mod.TYPE} or string samples) among the streams found ({names})")
    if len(hits) > 1:
        raise SynergyInputError(f"--markers {name}: names {len(hits)} marker streams "
                                f"({', '.join(sorted(i.name() for i in hits))}); name one")
    if hits[0].channel_count() != 1:
        raise SynergyInputError(f"--markers {name}: stream {hits[0].name()!r} has {hits[0].channel_count()} "
                                "channels; a marker stream has one")
    return hits[0]


def run_online(interface: str, subject: Subject | None, patterns: Sequence[str], *, model: ArmModel | None = None,
               markers: str | None = None, record: bool = True, duration: float | None = None,
               timeout: float = 0.2, wait: float = 10.0, target: str | None = None,
               out_name: str = "synergy-online", network: str = "machine",
               say: Callable[[str], None] = print, on_step: Callable[[Drive], None] | None = None) -> Run:
    """Follow the streams named by ``patterns`` (:func:`toolkit.streams.lsl.matches`) and step
    ``interface`` on them (module notes) until they end, ``duration`` s pass or Ctrl-C. ``model``:
    the general interface's model (default: the subject's). With ``record`` the streams must
    carry every log column of the modality (``Run.recorded``); ``markers`` names the stream that
    marks its trials. ``on_step(drive)`` is called after each step, its output pushed (a viewer)."""
    timeout = check_timeout(timeout)
    if duration is not None:
        duration = check_timeout(duration, "--duration")
    if target is not None and target not in TARGETS:
        raise SynergyInputError(f"--target: {target!r} is not one of {', '.join(TARGETS)}")
    if interface not in INTERFACE_NAMES:
        raise SynergyInputError(f"--interface: {interface!r} is not one of {', '.join(INTERFACE_NAMES)}")
    if record and subject is None:
        raise SynergyInputError("-o: a session is a subject's; pass its userInfo.json with --user")
    pylsl = lsl.load(network)
    say(f"looking for LSL streams {', '.join(map(repr, patterns))} (up to {wait:g} s)")
    infos, seen = lsl.find(pylsl, patterns, wait)
    taken = [i for i in seen if i.name() == out_name]
    if taken:
        raise SynergyInputError(f"--out {out_name}: a stream of that name is already published "
                                f"({lsl.where(taken[0])}); stop it or choose another --out")
    infos = [i for i in infos if not markers_mod.is_marker_stream(i, pylsl)]
    if not infos:
        raise SynergyInputError(f"--in {' '.join(patterns)}: no LSL stream of that name or type appeared within "
                                f"{wait:g} s")
    marker_info = _marker_stream(pylsl, markers, seen) if markers is not None else None
    if interface == "general" and model is None:
        from toolkit.streams.general import subject_model

        assert subject is not None  # make_drive refuses a general interface without one
        model = subject_model(subject)
    with _frozen():
        return _follow(pylsl, interface, subject, patterns, infos, marker_info, model, record=record,
                       duration=duration, timeout=timeout, target=target, out_name=out_name, network=network,
                       say=say, on_step=on_step)


@contextlib.contextmanager
def _frozen():
    """Python's garbage collector leaves the objects made so far (the imports', the model's) alone:
    a full collection walks them all, milliseconds. Collected and frozen before any inlet
    subscribes, so that no sensor waiting for its consumer waits for the collection."""
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def _follow(pylsl, interface: str, subject: Subject | None, patterns: Sequence[str], infos: list, marker_info,
            model: ArmModel | None, *, record: bool, duration: float | None, timeout: float, target: str | None,
            out_name: str, network: str, say: Callable[[str], None], on_step: Callable[[Drive], None] | None) -> Run:
    """:func:`run_online` from the streams found on: connect, check the channels, follow."""
    modality = MODALITY[interface]
    # The marker inlet first: subscribed before the inputs, it misses no marker that a publisher
    # waiting for consumers on its data streams pushes.
    marker_inlet = inputs_mod.open_inlet(pylsl, marker_info, network)[0] if marker_info is not None else None
    ins = inputs_mod.open_inputs(pylsl, infos, network)
    where = inputs_mod.channel_map(ins)
    pacing = pacing_channel(interface, model)
    if pacing not in where:
        raise SynergyInputError(f"--in {' '.join(patterns)}: no channel labelled {pacing} on the streams found "
                                f"({inputs_mod.describe_inputs(ins)}); its stream paces the {interface} interface")
    pace_index = where[pacing][0]
    pace = ins[pace_index]
    if pace.rate <= 0:
        raise SynergyInputError(f"stream {pace.name!r}: irregular (nominal rate 0); the stream carrying "
                                f"{pacing} paces the interface and needs a nominal rate")
    assert pace.dt is not None
    drive = make_drive(interface, subject, pace.dt, model, say)
    missing = [c for c in drive.required if c not in where]
    if missing:
        raise SynergyInputError(f"--in {' '.join(patterns)}: no channel labelled {', '.join(missing)} on the streams "
                                f"found ({inputs_mod.describe_inputs(ins)}); the {interface} interface needs "
                                f"{', '.join(drive.required)}")
    drive.bind(set(where))
    columns = session.recorded_channels(modality) if record else ()
    missing = [c for c in columns if c not in where]
    if missing:
        raise SynergyInputError(f"-o: the session log of a {modality} trial needs channels {', '.join(missing)}, "
                                f"not on the streams found ({inputs_mod.describe_inputs(ins)})")
    if record and "loc" not in where and target is None and marker_info is None:
        raise SynergyInputError("-o: no stream carries the target (channel loc); name it with --target")
    if layout.BUTTON not in where:
        say("no input stream has a 'button' channel: the interface stays off and the elbow held")
    lo, hi = PLATFORM_DT / DT_TOLERANCE, PLATFORM_DT * DT_TOLERANCE
    if record and not lo <= pace.dt <= hi:
        raise SynergyInputError(f"-o: stream {pace.name!r} steps every {pace.dt:.4g} s; a VRProEP session log needs "
                                f"the platform's step within {lo:.4g}..{hi:.4g} s (1/90 s); leave -o out")
    marks = None
    if marker_inlet is not None and marker_info is not None:
        need_target = record and "loc" not in where and target is None
        marks = markers_mod.Markers(marker_inlet, marker_info.name(), need_target, say)
    out_info = pylsl.StreamInfo(out_name, "ElbowReference", len(OUTPUT_CHANNELS), pace.rate, pylsl.cf_double64,
                                f"synergy-online-{out_name}")
    lsl.describe(out_info, OUTPUT_CHANNELS, ("rad", "", "", "", ""))
    outlet = pylsl.StreamOutlet(out_info, 0, 360)
    if subject is not None:
        who = f"{subject.trial_side(modality)} arm, subject {subject.name!r}"
    else:
        who = f"model {model.model.name!r}" if model is not None else ""
    say(f"following {', '.join(i.name for i in ins)}{f'; trials marked by {marks.name}' if marks else ''}; "
        f"interface {interface}, dt {pace.dt:.6g} s, at {pace.rate:g} Hz ({who}); publishing {out_name}")
    loop = _Loop(drive, ins, pace_index, where, columns, target, timeout, _Reporter(say), pylsl, outlet, marks)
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
    def __init__(self, drive: Drive, ins, pace_index, where, columns, target, timeout, reporter, pylsl, outlet,
                 marks: markers_mod.Markers | None):
        self.drive, self.ins, self.pace = drive, ins, ins[pace_index]
        self.others = [(inp, f"stream {inp.name}", inp.rate <= 0 and inp.labels == [layout.BUTTON])
                       for k, inp in enumerate(ins) if k != pace_index]
        self.where, self.columns, self.timeout, self.rep = where, columns, timeout, reporter
        self._recorded = [(ins[where[c][0]], where[c][1]) for c in columns]
        self.target_loc = float(TARGETS.index(target)) if target is not None else (0.0 if marks else None)
        self.pylsl, self.outlet, self.marks = pylsl, outlet, marks
        self.run = Run()
        self.rows: list[tuple[float, ...]] = []
        self.stamps: list[float] = []
        self.started = False
        self.t0 = 0.0  # the first stepped sample's stamp
        self.on_step: Callable[[Drive], None] | None = None
        self._button = where.get(layout.BUTTON)

    def _value(self, label: str) -> float:
        i, k = self.where[label]
        latest = self.ins[i].latest
        return 0.0 if latest is None else latest[k]  # None: an event stream not yet heard (checked)

    def _publish(self, stamp: float, held: bool) -> None:
        d = self.drive
        self.outlet.push_sample([-d.reference, float(d.enabled), float(d.limited), float(d.saturated), float(held)],
                                stamp)

    def _hold(self, kind: str, message: str, stamp: float) -> None:
        self.rep.hold(kind, message)
        self.drive.hold()
        self._publish(stamp, True)

    def follow(self, duration: float | None) -> Run:
        clock, lost_error = self.pylsl.local_clock, lsl.lost_error(self.pylsl)
        pace, timeout, rep, marks = self.pace, self.timeout, self.rep, self.marks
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
                    self.run.ended = f"stream {pace.name!r} ended" + _unread(pace.inlet)
                    break
                now = clock()
                if sample is None:
                    if not self.started and now - silent_since >= timeout:
                        rep.hold("waiting", f"stream {pace.name!r}: connected, no sample yet; waiting")
                        rep.counts.pop("waiting")  # nothing held: no reference yet
                    elif now - silent_since >= timeout:
                        silent_since = now
                        self._hold("stale", f"stream {pace.name!r}: no sample for {timeout:g} s; elbow held at "
                                   f"{math.degrees(-self.drive.reference):.1f} deg (qE) until samples return", now)
                    if marks is not None:
                        marks.poll(lost_error)
                    continue
                if "stale" in rep.active:
                    rep.clear("stale", f"stream {pace.name!r}: samples again after {now - last_arrival:.2f} s; "
                              "resuming")
                silent_since = now
                if ts <= last_ts:
                    self._hold("out of order", f"stream {pace.name!r}: timestamp {ts:.6f} is not after the last one "
                               f"({last_ts:.6f}): out of order or the clock was set back; not integrated, elbow held",
                               now)
                    last_arrival = now
                    continue
                # Stamped ahead of this clock: the sender's clock jumped. (Comparing the stamps'
                # advance with the pulls' would mistake a loop catching up on a backlog for one.)
                if ts - now > timeout:
                    jump = ts - (last_ts if last_ts > -math.inf else now)
                    self._hold("clock jump", f"stream {pace.name!r}: timestamps jumped {jump:.3f} s ahead, "
                               f"{ts - now:.3f} s ahead of this machine's clock; not integrated, elbow held until "
                               "they return", now)
                    last_arrival = now
                    continue
                rep.clear("out of order")
                rep.clear("clock jump")
                last_ts, last_arrival = ts, now
                pace.latest, pace.latest_ts = sample, ts
                self._step(ts, tol, now, clock, lost_error)
                if marks is not None:
                    marks.poll(lost_error)
        except KeyboardInterrupt:
            self.run.ended = "interrupted"
        if marks is not None:
            marks.poll(lost_error, last=True)  # what arrived since the last pass
        self.run.held = dict(rep.counts)
        if self.rows and self.columns:
            self._session(tol)
        return self.run

    def _step(self, ts: float, tol: float, pulled: float, clock, lost_error) -> None:
        deadline = pulled + self.timeout
        for inp, kind, event_button in self.others:
            inp.advance(ts, tol, deadline, clock, lost_error)
            if not inp.current(ts, self.timeout) and not event_button:
                why = "lost" if inp.lost else f"no sample within {self.timeout:g} s of {ts:.3f}"
                self._hold(kind, f"stream {inp.name!r}: {why}; elbow held", ts)
                return
            if kind in self.rep.active:
                self.rep.clear(kind, f"stream {inp.name!r}: current again; resuming")
        drive, value = self.drive, self._value
        bad = drive.read(value)
        if bad:
            self._hold("not finite", f"sample at {ts:.3f}: {', '.join(bad)} not finite; not integrated, elbow held", ts)
            return
        self.rep.clear("not finite")
        button = self._button
        pressed = False
        if button is not None:
            latest = self.ins[button[0]].latest
            pressed = latest is not None and latest[button[1]] > 0.5
        was_on = drive.enabled
        try:
            drive.step(pressed, not self.started)
        except SynergyInputError as exc:
            self._hold("refused", f"sample at {ts:.3f}: {exc}; not integrated, elbow held", ts)
            return
        self._publish(ts, False)
        self.run.loop_s.append(clock() - pulled)
        self.rep.clear("refused")
        on = drive.enabled
        if not self.started:
            self.started, self.t0 = True, ts
        qe = value("qE")
        t = value("t") if "t" in self.where else ts - self.t0
        self.run.reference.append((t, qe, -drive.reference if on else None, on))
        if self.on_step is not None:
            self.on_step(drive)
        if self.columns:
            self._record(ts, t, value("loc") if "loc" in self.where else self.target_loc, was_on)

    def _record(self, ts: float, t: float, loc, was_on: bool) -> None:
        """One session-log row (``enable`` lags the interface by one step, as the platform logged
        it); a row the log cannot hold (a channel not finite, ``loc`` not a target index) is left
        out of the log, and said."""
        # A tuple of floats: the collector stops tracking it, so that no collection walks the rows.
        row = (t, loc, float(was_on), *[inp.latest[k] for inp, k in self._recorded])
        bad = [name for name, v in zip(("t", "loc", "enable", *self.columns), row, strict=True) if not math.isfinite(v)]
        if bad or loc not in (0.0, 1.0, 2.0, 3.0):
            what = f"{', '.join(bad)} not finite" if bad else f"loc {loc!r} is not a target index 0..3"
            self.rep.hold("not recorded", f"sample at {t:.3f}: {what}; stepped, but left out of the session log")
            return
        self.rep.clear("not recorded")
        self.rows.append(row)
        self.stamps.append(ts)

    def _session(self, tol: float) -> None:
        """``Run.recorded`` from the rows; with markers, the rows of each marked trial, its target
        set and, without a ``t`` channel, its time from its first sample."""
        data = np.array(self.rows, dtype=float)
        names = ["t", "loc", "enable", *self.columns]
        rec = {name: data[:, k].copy() for k, name in enumerate(names)}
        if self.marks is not None:
            stamps = np.array(self.stamps)
            pieces = self.marks.pieces(stamps, tol)
            for rows, target in pieces:
                if target is not None:
                    rec["loc"][rows] = float(target)
                if "t" not in self.where:
                    rec["t"][rows] = stamps[rows] - stamps[rows.start]
            self.run.pieces = [rows for rows, _ in pieces]
        self.run.recorded = rec


def _unread(inlet) -> str:
    """What a lost inlet still held: liblsl reports the loss before the samples it buffered."""
    try:
        left = int(inlet.samples_available())
    except Exception:  # noqa: BLE001 - a lost inlet's count is only informative
        return ""
    return f" ({left} samples it sent were not read before it closed)" if left > 0 else ""


def reference_csv(run: Run) -> str:
    """``t, qE, ref, enabled`` as ``synergy replay -o`` writes them (ref empty while off)."""
    rows = "".join(f"{t!r},{q!r},{'' if r is None else repr(r)},{e}\n" for t, q, r, e in run.reference)
    return "t,qE,ref,enabled\n" + rows
