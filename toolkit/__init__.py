"""synergy-toolkit: task-space synergies for upper-limb prostheses.

The public API (``__all__``) is importable from here, ``from toolkit import ArmModel``; see the
README for the data flow. Names are imported on first use (PEP 562), so ``import toolkit`` and a
command that needs a few modules do not load Pinocchio, SciPy's optimisers or CasADi. Submodules
are reached as attributes too (``toolkit.analysis.dataset``), also loaded on first use.

``toolkit.replay`` is the function :func:`toolkit.recordings.replay.replay`.

The stages, in the order data flows (each package's docstring says what it owns and may import):
``errors``/``protocol`` -> ``runtime`` -> ``io`` -> ``arm`` -> ``synergy`` -> ``recordings`` ->
``streams`` -> ``analysis`` -> ``viz`` -> ``report`` -> ``cli``. Only ``toolkit.cli`` imports :mod:`planners`.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "toolkit.recordings.counterfactual": ("Counterfactual", "CounterfactualError"),
    "toolkit.errors": ("FrameError", "LogFormatError", "ModelError", "OutputExistsError", "PlannerError",
                       "ProsthesisError", "SubjectError", "SynergyError", "SynergyInputError"),
    "toolkit.arm.frames": ("direction_frame", "planar_angles"),
    "toolkit.synergy.interfaces": ("ElbowInterface", "EMGProportional", "JointSpaceSynergy", "Measurement",
                                   "TaskSpaceSynergy"),
    "toolkit.arm.model": ("ArmModel",),
    "toolkit.arm.prosthesis": ("PAPER_ELBOW", "VRPROEP_ELBOW", "Prosthesis"),
    "toolkit.recordings.reconstruct": ("Reconstruction",),
    "toolkit.recordings.replay": ("Agreement", "agreement", "replay"),
    "toolkit.arm.subject": ("DEFAULT_SUBJECT", "Subject"),
    "toolkit.synergy.general": ("GeneralSynergy",),
    "toolkit.recordings.trial": ("Tracker", "Trial"),
    "toolkit.arm.urdf": ("build_urdf", "validate_urdf", "write_urdf"),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}

__all__ = [
    "Agreement", "EMGProportional", "ElbowInterface", "JointSpaceSynergy", "Measurement", "TaskSpaceSynergy",
    "GeneralSynergy", "agreement", "direction_frame", "planar_angles", "replay",
    "ArmModel", "DEFAULT_SUBJECT", "FrameError", "LogFormatError", "ModelError", "OutputExistsError",
    "PAPER_ELBOW", "PlannerError", "Prosthesis", "ProsthesisError", "Subject", "SubjectError",
    "SynergyError", "SynergyInputError", "Tracker", "Trial", "VRPROEP_ELBOW", "build_urdf",
    "validate_urdf", "write_urdf",
    "Counterfactual", "CounterfactualError", "Reconstruction",
]


def __getattr__(name: str):
    module = _MODULE_OF.get(name)
    if module is not None:
        value = getattr(importlib.import_module(module), name)
        globals()[name] = value  # later lookups skip this function
        return value
    if not name.startswith("_"):
        try:
            # Importing a submodule binds it here as an attribute (``toolkit.recordings.replay`` included).
            return importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.{name}":
                raise  # the submodule exists but needs a missing package: say which
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
