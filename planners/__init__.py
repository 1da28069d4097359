"""Planners: the paper's targets, able-bodied and simulated prosthesis-user reaches, an optimal
reach, and a simulated experiment producing trials in the VRProEP log layout.

Modules, each importing only those before it: :mod:`planners.targets` (table of method.md
section 5); :mod:`planners.user_parameters` (one virtual user's parameters);
:mod:`planners.population` (the fitted population model; the shipped model,
``population_model.json``, is the default of the simulated experiment);
:mod:`planners.hinge` (the platform's elbow hinge, fitted); :mod:`planners.behaviour` (a fitted
user turned into one reach's plan); :mod:`planners.reach` (minimum-jerk AB reach by differential
IK on :class:`toolkit.arm.model.ArmModel`, and ``Motion``); the simulated prosthesis users, driving
:mod:`toolkit.synergy.interfaces`: :mod:`planners.interface_driver` (measurement and button),
:mod:`planners.users` (what the users share: assumptions, timing, recording, elbow, plan),
:mod:`planners.posture` (the JS/EP final posture), :mod:`planners.corrective` (the corrective
phase), :mod:`planners.ts_user`, :mod:`planners.js_user`, :mod:`planners.ep_user`;
:mod:`planners.optimal` (CasADi/ipopt best case under the task-space synergy);
:mod:`planners.log_frame` (standing -> log frame, ``Motion`` -> ``Trial``), :mod:`planners.subjects`
(sampled or population subjects), :mod:`planners.experiment` (the protocol, its tasks and seeds),
:mod:`planners.summary` (a run's per-trial figures and table); :mod:`planners.features` and
:mod:`planners.calibrate` (fit the virtual users on recorded logs), :mod:`planners.girdle` (the
shoulder girdle's coupling fitted per subject) and :mod:`planners.crossval` (leave-one-subject-out
check of the fit).
"""

from planners.calibrate import calibrate
from planners.crossval import leave_one_out
from planners.ep_user import ep_reach
from planners.experiment import run_experiment
from planners.js_user import js_reach
from planners.log_frame import motion_to_trial, to_log
from planners.optimal import optimal_reach, resimulate
from planners.population import PopulationModel, default_model
from planners.reach import Motion, able_bodied_reach, start_posture
from planners.subjects import sample_subjects
from planners.targets import arm_length, target_position, targets
from planners.ts_user import ts_reach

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
