"""The experiment's vocabulary, shared by every stage: modalities, targets, trackers and arm sides.

A leaf module: it imports nothing of the toolkit, so the subject (which names its modality) and the
recordings (which name their folders and trackers) can both use it.
"""

MODALITIES = ("AB", "EP", "TS", "JS")
"""Able-bodied, sEMG proportional, task-space synergy, joint-space synergy."""
MODALITY_FOLDERS = {"AB": "Able", "EP": "EMG", "TS": "Jac", "JS": "Lin"}
"""VRProEP folder name of each modality."""
TARGETS = ("close", "mid", "far", "high")
"""Target names by the log's ``loc`` index (0 Close, 1 Mid, 2 Far, 3 High)."""
TARGET_TABLE: dict[str, tuple[float, float, float]] = {
    "start": (0.5, 0.5, 0.0),
    "close": (0.75, 0.65, 0.12),
    "mid": (1.0, 0.65, -0.12),
    "far": (1.5, 0.65, 0.0),
    "high": (1.0, 0.9, 0.0),
}
"""The protocol's positions (method.md section 5): forward in arm lengths, up in heights, to the
right in metres, from the initial standing position; two decimals each."""
TRACKERS = ("upper_arm", "forearm", "acromion", "c7")
"""Tracker names; log suffixes ``UA``, ``E``, ``SH``, ``UB``. ``forearm`` only in AB trials."""
TRACKER_SUFFIX = {"upper_arm": "UA", "forearm": "E", "acromion": "SH", "c7": "UB"}
SIDES = ("right", "left")
"""The arm a trial used."""
SIMULATED = "simulated"
"""``Trial.extra`` column (1.0 at every sample) of a trial simulated by :mod:`planners`, written to
its log: its tracker angle channels are segment elevations, not the Unity Euler angles the
platform logged (``planners.log_frame``), so :mod:`toolkit.recordings.reconstruct` refuses it. The
platform never wrote this column."""
