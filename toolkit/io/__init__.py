"""The format layer: JSON text with limits (:mod:`~toolkit.io.json_text`) and atomic, set-wise output
(:mod:`~toolkit.io.atomic`).

May import: :mod:`toolkit.errors` and :mod:`toolkit.runtime` only. The VRProEP log format, which
builds trials and subjects, lives with the recordings (:mod:`toolkit.recordings.log_format`).
"""
