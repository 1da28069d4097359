"""Toolkit exceptions.

Every error the toolkit raises on bad input is a ``SynergyError``; the message names the
field (or file), the offending value and what is accepted.
"""

from __future__ import annotations


class SynergyError(Exception):
    """Base class of every toolkit error."""


class SubjectError(SynergyError, ValueError):
    """A subject measurement is missing, non-finite or outside its plausible range."""


class ProsthesisError(SynergyError, ValueError):
    """A prosthesis description is inconsistent (limits not ordered, non-positive speed...)."""


class ModelError(SynergyError, ValueError):
    """A URDF or kinematic model is malformed, or a joint/frame name is unknown."""


class FrameError(SynergyError, ValueError):
    """A frame cannot be built (zero-length direction, straight arm: plane undefined)."""


class LogFormatError(SynergyError, ValueError):
    """A VRProEP log or userInfo file is malformed; the message names the file."""


class SynergyInputError(SynergyError, ValueError):
    """A measurement fed to a synergy or interface is non-finite or has the wrong shape."""


class PlannerError(SynergyError, ValueError):
    """A planning request is invalid (unknown target or modality, unreachable target...)."""


class OutputExistsError(SynergyError, FileExistsError):
    """An output file exists and ``force`` was not given."""


class ViewerError(SynergyError, RuntimeError):
    """The live viewer's server could not start or stopped answering (e.g. a port in use)."""


class DataQualityWarning(UserWarning):
    """Legal but suspect data (a sensor sample out of its scale, a tracker dropout) that a
    computation flagged and worked around; the message names the file and the samples."""


class CacheWarning(UserWarning):
    """A cache file of the right name could not be used (another shape or layout): it is ignored
    and its entries recomputed; the message names the file."""
