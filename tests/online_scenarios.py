"""LSL scenarios of ``synergy stream`` and ``synergy online``, run by tests/test_online.py inside
a network namespace with loopback only (``python -m tests.online_scenarios NAME DIR``; never
imported by the test process, which opens no LSL socket). Each scenario runs the commands as
subprocesses, plays the sensors where it needs faults, records the output stream, and prints one
JSON object on its last stdout line for the test to check.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
S1 = ROOT / "tests/data/vrproep/Raw/S1"
USER = S1 / "userInfo.json"
LOG = S1 / "Data/Jac/Motion/session_3/i_1.csv"
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
SPEED = 4.0
WAIT = 60
"""How long online waits for its streams: scenarios run side by side, and a stream's process may
take seconds to start on a loaded machine."""


def synergy(*args: str) -> list[str]:
    return [sys.executable, "-m", "toolkit.cli", *map(str, args)]


def online(out: Path, *extra: str, name: str = "T") -> subprocess.Popen:
    cmd = synergy("online", "--interface", "ts", "--user", USER, "--in", name, "--wait", WAIT, *extra)
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV, cwd=out)


def finish(proc: subprocess.Popen, timeout: float = 90.0) -> dict:
    out, err = proc.communicate(timeout=timeout)
    return {"rc": proc.returncode, "out": out, "err": err}


class Output:
    """The ``synergy-online`` stream's samples (channels, then the timestamp and the local clock
    at the pull), read in a thread until it closes."""

    def __init__(self, pylsl, name: str = "synergy-online") -> None:
        from toolkit.streams import lsl

        found = pylsl.resolve_byprop("name", name, 1, 15.0)
        if not found:
            raise SystemExit(f"no {name} stream")
        self.inlet = pylsl.StreamInlet(found[0], max_buflen=360, recover=False)
        self.inlet.open_stream(5.0)
        self.samples: list[list[float]] = []
        self._lost = lsl.lost_error(pylsl)
        self.clock = pylsl.local_clock
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self) -> None:
        while True:
            try:
                s, ts = self.inlet.pull_sample(timeout=0.2)
            except self._lost:
                return
            if s is not None:
                self.samples.append([*s, ts, self.clock()])


class Sensors:
    """The log's streams (as ``synergy stream`` lays them out), pushed here so that a scenario can
    pause them, spoil a sample, bend the clock or leave the button out."""

    def __init__(self, pylsl, name: str = "T", button: bool = True) -> None:
        from toolkit.recordings.subject_files import read_subject
        from toolkit.recordings.vrproep import read_trial
        from toolkit.streams import layout, lsl

        self.pylsl = pylsl
        trial = read_trial(LOG, subject=read_subject(USER))
        cols = layout.columns(trial)
        self.plan = [p for p in layout.streams("TS") if button or p[0] != "button"]
        self.outlets, self.rows = [], []
        for suffix, kind, channels in self.plan:
            info = pylsl.StreamInfo(f"{name}-{suffix}", kind, len(channels), layout.RATE * SPEED, pylsl.cf_double64,
                                    f"scenario-{name}-{suffix}")
            lsl.describe(info, channels, [layout.unit(c) for c in channels])
            info.desc().append_child("synergy").append_child_value("dt", repr(1.0 / layout.RATE))
            self.outlets.append(pylsl.StreamOutlet(info))
            self.rows.append([list(r) for r in zip(*(cols[c].tolist() for c in channels), strict=True)])
        self.n = trial.n

    def wait_for_consumers(self) -> None:
        end = time.monotonic() + 20
        while not all(o.have_consumers() for o in self.outlets) and time.monotonic() < end:
            time.sleep(0.01)

    def spoil(self, k: int, channel: str, value: float) -> None:
        for (_, _, channels), rows in zip(self.plan, self.rows, strict=True):
            if channel in channels:
                rows[k][channels.index(channel)] = value

    def push(self, pause_at: int | None = None, pause: float = 0.0, stamp_of=None, marker=None) -> None:
        """The log's samples in turn; ``marker`` ``(outlet, k, text)`` pushes ``text`` at sample ``k``."""
        period = 1.0 / (90.0 * SPEED)
        start = self.pylsl.local_clock() + 0.05
        for k in range(self.n):
            stamp = start + k * period + (pause if pause_at is not None and k >= pause_at else 0.0)
            delay = stamp - self.pylsl.local_clock()
            if delay > 0:
                time.sleep(delay)
            if stamp_of is not None:
                stamp = stamp_of(k, stamp)
            for outlet, rows in zip(self.outlets, self.rows, strict=True):
                outlet.push_sample(rows[k], stamp)
            if marker is not None and k == marker[1]:
                marker[0].push_sample([marker[2]], stamp)
        time.sleep(1.0)
        while self.outlets:
            self.outlets.pop()


def scenario_replay(tmp: Path, interface: str = "ts", log: str = str(LOG)) -> dict:
    """``synergy stream`` of a log into ``synergy online``, session and reference written."""
    proc = subprocess.Popen(synergy("online", "--interface", interface, "--user", USER, "--in", "T", "--wait", WAIT,
                                    "-o", tmp / "session", "--reference-out", tmp / "ref.csv"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV, cwd=tmp)
    stream = subprocess.run(synergy("stream", log, "--name", "T", "--speed", SPEED), capture_output=True, text=True,
                            env=ENV, timeout=90)
    return {"online": finish(proc), "stream": {"rc": stream.returncode, "err": stream.stderr}}


def scenario_view(tmp: Path) -> dict:
    """``synergy online --view``: the live viewer on 127.0.0.1 follows the run."""
    proc = online(tmp, "--view", "--reference-out", tmp / "ref.csv")
    stream = subprocess.run(synergy("stream", LOG, "--name", "T", "--speed", SPEED, "--wait", "60"),
                            capture_output=True, text=True, env=ENV, timeout=120)
    return {"online": finish(proc), "stream": {"rc": stream.returncode, "err": stream.stderr}}


def scenario_dataset(tmp: Path) -> dict:
    """``synergy stream`` of a data set's TS trials (two logs) into one online session."""
    proc = online(tmp, "-o", tmp / "session", "--reference-out", tmp / "ref.csv")
    stream = subprocess.run(synergy("stream", ROOT / "tests/data/vrproep", "--modality", "TS", "--name", "T",
                                    "--speed", SPEED), capture_output=True, text=True, env=ENV, timeout=90)
    return {"online": finish(proc), "stream": {"rc": stream.returncode, "err": stream.stderr}}


CUT = 250
"""Where the marked data set cuts i_1: its row 249 is in an enabled stretch."""


def marked_dataset(tmp: Path) -> Path:
    """A small TS data set of S1's logs (a copy): i_1; i_2, i_1's first CUT rows (it ends with the
    interface on); i_3, i_1 from row CUT (it starts on); i_30."""
    root = tmp / "data" / "Raw" / "S1"
    folder = root / "Data/Jac/Motion/session_3"
    folder.mkdir(parents=True)
    for name in ("userInfo.json", "avatarInfo.json"):
        shutil.copy(S1 / name, root)
    head, *rows = LOG.read_text().splitlines(keepends=True)
    for name, part in (("i_1", rows), ("i_2", rows[:CUT]), ("i_3", rows[CUT:])):
        (folder / f"{name}.csv").write_text(head + "".join(part))
    shutil.copy(S1 / "Data/Jac/Motion/session_3/i_30.csv", folder)
    return tmp / "data"


def scenario_markers(tmp: Path) -> dict:
    """``synergy stream`` of :func:`marked_dataset` into ``synergy online --markers``."""
    data = marked_dataset(tmp)
    proc = online(tmp, "--markers", "T", "-o", tmp / "session", "--reference-out", tmp / "ref.csv")
    stream = subprocess.run(synergy("stream", data, "--name", "T", "--speed", SPEED), capture_output=True, text=True,
                            env=ENV, timeout=90)
    return {"online": finish(proc), "stream": {"rc": stream.returncode, "err": stream.stderr}}


def scenario_general(tmp: Path, model: str = "user") -> dict:
    """``synergy stream --joints`` of the TS log into ``synergy online --interface general`` on the
    subject's model, from its userInfo.json (``model`` "user") or as a URDF (``"urdf"``)."""
    if model == "urdf":
        done = subprocess.run(synergy("urdf", "--user", USER, "--prosthesis", "vrproep", "-o", tmp / "S1.urdf"),
                              capture_output=True, text=True, env=ENV, timeout=60)
        assert done.returncode == 0, done.stderr
        which = ("--urdf", str(tmp / "S1.urdf"))
    else:
        which = ("--user", str(USER))
    proc = subprocess.Popen(synergy("online", "--interface", "general", *which, "--in", "T", "--wait", WAIT,
                                    "--reference-out",
                                    tmp / "ref.csv"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV, cwd=tmp)
    stream = subprocess.run(synergy("stream", LOG, "--joints", "--name", "T", "--speed", SPEED), capture_output=True,
                            text=True, env=ENV, timeout=90)
    return {"online": finish(proc), "stream": {"rc": stream.returncode, "err": stream.stderr}}


def _faulty(tmp: Path, button: bool = True, record: bool = False, marker: str | None = None, **push) -> dict:
    from toolkit.streams import lsl

    pylsl = lsl.load("machine")
    sensors = Sensors(pylsl, button=button)
    spoil = push.pop("spoil", None)
    if spoil is not None:
        sensors.spoil(*spoil)
    extra = ("-o", str(tmp / "session")) if record else ()
    if marker is not None:  # a marker stream that says `marker` at sample 300
        info = pylsl.StreamInfo("T-markers", "Markers", 1, 0.0, pylsl.cf_string, "scenario-markers")
        push["marker"] = (pylsl.StreamOutlet(info), 300, marker)
        extra += ("--markers", "T")
    proc = online(tmp, "--reference-out", tmp / "ref.csv", *extra)
    sensors.wait_for_consumers()
    output = Output(pylsl)
    sensors.push(**push)
    result = finish(proc)
    output.thread.join(5.0)
    return {"online": result, "output": output.samples}


def scenario_stall(tmp: Path) -> dict:
    """The sensors stop for 1 s in the middle of an enabled stretch, then go on (a loop still
    catching up on a backlog sees the rest of the silence)."""
    return _faulty(tmp, pause_at=300, pause=1.0)


def scenario_nan(tmp: Path) -> dict:
    return _faulty(tmp, spoil=(300, "gUA", math.nan))


def scenario_nan_hand(tmp: Path) -> dict:
    """A hand channel (recorded, not read by the interface) not finite in one sample."""
    return _faulty(tmp, record=True, spoil=(300, "xHand", math.nan))


def scenario_backwards(tmp: Path) -> dict:
    """One pacing sample stamped 50 ms before the last one (a clock set back)."""
    return _faulty(tmp, stamp_of=lambda k, stamp: stamp - 0.05 if k == 300 else stamp)


def scenario_jump(tmp: Path) -> dict:
    """The sensors' clock jumps 5 s ahead at sample 300 (and stays there)."""
    return _faulty(tmp, stamp_of=lambda k, stamp: stamp + 5.0 if k >= 300 else stamp)


def scenario_bad_marker(tmp: Path) -> dict:
    """The marker stream says something that is not a trial marker."""
    return _faulty(tmp, record=True, marker="trial_begin")


def scenario_no_button(tmp: Path) -> dict:
    return _faulty(tmp, button=False)


def scenario_missing_channel(tmp: Path) -> dict:
    """One stream with gUA and aDotUA only: ts needs qE, general its joints, and no stream
    marks trials: three online runs against it at once."""
    from toolkit.streams import lsl

    pylsl = lsl.load("machine")
    info = pylsl.StreamInfo("T-motion", "Mocap", 2, 90.0, pylsl.cf_double64, "scenario-short")
    lsl.describe(info, ["gUA", "aDotUA"], ["rad", "rad/s"])
    outlet = pylsl.StreamOutlet(info)
    procs = {"ts": online(tmp, "--wait", "3"), "markers": online(tmp, "--wait", "3", "--markers", "M"),
             "general": subprocess.Popen(synergy("online", "--interface", "general", "--user", USER, "--in", "T",
                                                 "--wait", "3"),
                                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)}
    runs = {key: finish(proc) for key, proc in procs.items()}
    del outlet
    return runs


def scenario_duplicate(tmp: Path) -> dict:
    """Two outlets named T-motion: online refuses, and so does ``synergy stream --name T``."""
    from toolkit.streams import lsl

    pylsl = lsl.load("machine")
    outlets = []
    for source in ("a", "b"):
        info = pylsl.StreamInfo("T-motion", "Mocap", 1, 90.0, pylsl.cf_double64, f"scenario-dup-{source}")
        outlets.append(pylsl.StreamOutlet(info))
    result = finish(online(tmp, "--wait", "3"))
    stream = subprocess.run(synergy("stream", LOG, "--name", "T"), capture_output=True, text=True, env=ENV,
                            timeout=60)
    outlets.clear()
    return {"online": result, "stream": {"rc": stream.returncode, "err": stream.stderr}}


def scenario_sigterm(tmp: Path) -> dict:
    """SIGTERM to online 3 s into a log streamed in real time: the session so far is written whole."""
    proc = online(tmp, "-o", tmp / "session", "--reference-out", tmp / "ref.csv")
    stream = subprocess.Popen(synergy("stream", LOG, "--name", "T"), stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env=ENV)
    assert proc.stderr is not None
    err: list[str] = []
    reader = threading.Thread(target=lambda: err.extend(proc.stderr), daemon=True)
    reader.start()
    deadline = time.monotonic() + 60
    while not any(line.startswith("following") for line in err) and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(3.0)
    proc.send_signal(signal.SIGTERM)
    out = proc.stdout.read() if proc.stdout is not None else ""
    proc.wait(timeout=60)
    reader.join(10)
    stream.send_signal(signal.SIGTERM)
    _, s_err = stream.communicate(timeout=30)
    return {"online": {"rc": proc.returncode, "out": out, "err": "".join(err)},
            "stream": {"rc": stream.returncode, "err": s_err}}


if __name__ == "__main__":
    name, folder = sys.argv[1], Path(sys.argv[2])
    print(json.dumps(globals()[f"scenario_{name}"](folder, *sys.argv[3:])))
