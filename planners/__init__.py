"""Planners: the paper's targets, able-bodied and simulated prosthesis-user reaches, an optimal
reach, and a simulated experiment producing trials in the VRProEP log layout.

Modules: :mod:`planners.targets` (table of method.md section 5), :mod:`planners.reach`
(minimum-jerk AB reach by differential IK on :class:`toolkit.arm.model.ArmModel`, and ``Motion``),
:mod:`planners.users` (TS/JS/EP users driving :mod:`toolkit.synergy.interfaces`),
:mod:`planners.experiment` (protocol, standing -> log frame, ``Trial`` output) and
:mod:`planners.optimal` (CasADi/ipopt best case under the task-space synergy).
:mod:`planners.calibrate` fits the virtual users on recorded logs (the shipped population model,
``population_model.json``, is the default of the simulated experiment) and
:mod:`planners.behaviour` turns a fitted user into one reach's plan and the platform's hinge.
"""

from planners.calibrate import calibrate
from planners.crossval import leave_one_out
from planners.experiment import motion_to_trial, run_experiment, sample_subjects, to_log
from planners.optimal import optimal_reach, resimulate
from planners.population import PopulationModel, default_model
from planners.reach import Motion, able_bodied_reach, start_posture
from planners.targets import arm_length, target_position, targets
from planners.users import ep_reach, js_reach, ts_reach

__all__ = [
    "Motion",
    "able_bodied_reach",
    "arm_length",
    "ep_reach",
    "js_reach",
    "motion_to_trial",
    "optimal_reach",
    "resimulate",
    "run_experiment",
    "sample_subjects",
    "start_posture",
    "target_position",
    "targets",
    "to_log",
    "ts_reach",
    "PopulationModel",
    "calibrate",
    "default_model",
    "leave_one_out",
]
