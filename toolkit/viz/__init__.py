"""Every scene and figure: what a scene shows (:mod:`toolkit.viz.skeleton`: a model's, a trial's or a
URDF's moving points and geometry), that scene as meshcat commands
(:mod:`toolkit.viz.meshcat_commands`), exported as one offline HTML file (:mod:`toolkit.viz.scene`)
or played in a live meshcat viewer on the loopback interface (:mod:`toolkit.viz.live`), trial
figures (:mod:`toolkit.viz.plots`), the analysis' metric, learning and case-study figures
(:mod:`toolkit.viz.figures`) and the publication files every figure is written as, a 300-dpi PNG
beside vector PDF and SVG (:mod:`toolkit.viz.publication`).

May import: :mod:`toolkit.analysis`, :mod:`toolkit.recordings` and the layers below them.

The names below are imported on first use, so loading one half (e.g. the CLI's ``preview``)
does not pay for the other's dependencies (matplotlib, scipy).
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "export_preview": "scene", "preview_html": "scene", "export_skeleton": "scene",
    "model_skeleton": "skeleton", "trial_skeleton": "skeleton", "urdf_skeleton": "skeleton",
    "geometry_bodies": "skeleton",
    "LiveViewer": "live", "view_motion": "live",
    "last_trials": "plots", "plot_hand_paths": "plots", "plot_joint_paths": "plots", "plot_summary": "plots",
    "plot_trials": "plots",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'toolkit.viz' has no attribute {name!r}")
    return getattr(importlib.import_module(f"toolkit.viz.{_EXPORTS[name]}"), name)
