"""Every scene and figure: meshcat scenes exported as one offline HTML file (:mod:`toolkit.viz.scene`),
a live meshcat viewer on the loopback interface (:mod:`toolkit.viz.live`), trial figures
(:mod:`toolkit.viz.plots`) and the analysis' metric, learning and case-study figures
(:mod:`toolkit.viz.figures`).

May import: :mod:`toolkit.analysis`, :mod:`toolkit.recordings` and the layers below them.

The names below are imported on first use, so loading one half (e.g. the CLI's ``preview``)
does not pay for the other's dependencies (matplotlib, scipy).
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "export_preview": "scene", "preview_html": "scene", "model_skeleton": "scene", "trial_skeleton": "scene",
    "export_skeleton": "scene", "urdf_skeleton": "scene", "geometry_bodies": "scene",
    "LiveViewer": "live", "view_motion": "live",
    "last_trials": "plots", "plot_hand_paths": "plots", "plot_joint_paths": "plots", "plot_summary": "plots",
    "plot_trials": "plots",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'toolkit.viz' has no attribute {name!r}")
    return getattr(importlib.import_module(f"toolkit.viz.{_EXPORTS[name]}"), name)
