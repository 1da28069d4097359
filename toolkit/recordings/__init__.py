"""Recordings: trials in the VRProEP layout, and what the toolkit does with them.

Owns :mod:`~toolkit.recordings.trial` (:class:`Trial`, the one structure for recorded and simulated
reaches), :mod:`~toolkit.recordings.vrproep` (reading and writing the platform's logs),
:mod:`~toolkit.recordings.replay` (a log through the interface it was recorded with),
:mod:`~toolkit.recordings.reconstruct` (joint angles from the trackers) and
:mod:`~toolkit.recordings.counterfactual` (another synergy on the same shoulder motion).

May import: :mod:`toolkit.arm`, :mod:`toolkit.synergy` and the layers below them.
"""
