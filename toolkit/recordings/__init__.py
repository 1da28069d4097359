"""Recordings: trials in the VRProEP layout, and what the toolkit does with them.

Owns, in the order they build on each other:

- :mod:`~toolkit.recordings.trial` (:class:`Trial`, the one structure for recorded and simulated
  reaches);
- the platform's files: :mod:`~toolkit.recordings.log_format` (the log's columns and conventions),
  :mod:`~toolkit.recordings.trial_files` (finding and naming logs in the published layout),
  :mod:`~toolkit.recordings.subject_files` (``userInfo.json``, ``avatarInfo*.json``),
  :mod:`~toolkit.recordings.vrproep` (reading logs, one or many in batches),
  :mod:`~toolkit.recordings.log_writer` (writing them) and :mod:`~toolkit.recordings.log_key`
  (a log's cache key);
- :mod:`~toolkit.recordings.tracker_quality` (tracker dropouts, absurd coordinates and impossible
  jumps, found per sample and bridged before any metric);
- :mod:`~toolkit.recordings.replay` (a log through the interface it was recorded with);
- the reconstruction (joint angles from the trackers): :mod:`~toolkit.recordings.tracker_geometry`
  (the log's frame and tracker angles), :mod:`~toolkit.recordings.reconstruction_model` (the
  subject's model on a pelvis), :mod:`~toolkit.recordings.tracker_calibration` (the trackers'
  offsets, fitted from the trial) and :mod:`~toolkit.recordings.reconstruct` (the per-sample
  solve and its :class:`Reconstruction`);
- the counterfactual (another synergy on the same shoulder motion):
  :mod:`~toolkit.recordings.counterfactual` (one trial's replay),
  :mod:`~toolkit.recordings.counterfactual_dataset` (a data set's, cached) and
  :mod:`~toolkit.recordings.counterfactual_summary` (its tables and figure).

May import: :mod:`toolkit.arm`, :mod:`toolkit.synergy` and the layers below them.
"""
