"""The simulated subjects: sampled by height (:func:`sample_subjects`) or drawn, with their
behaviour, from a population model (:func:`population_subjects`; :func:`resolve_model` names
the model), and the arm each does its AB trials with (:func:`ab_subject`)."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

from planners.population import PopulationModel, default_model
from planners.user_parameters import UserParameters
from toolkit.arm.subject import Subject
from toolkit.errors import PlannerError

HEIGHT_RANGE = (1.55, 1.95)
"""Heights (m) :func:`sample_subjects` draws from (uniform), sex drawn 50/50."""


def sample_subjects(n: int, rng: np.random.Generator, height_range=HEIGHT_RANGE) -> list[Subject]:
    """``n`` subjects with heights uniform in ``height_range`` (m), sex 50/50, de Leva lengths
    (:meth:`Subject.from_height`), named ``SIM1..SIMn``."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise PlannerError(f"subjects: expected an integer >= 1, got {n!r}")
    out = []
    for i in range(int(n)):
        h = float(rng.uniform(*height_range))
        sex = "male" if rng.random() < 0.5 else "female"
        out.append(Subject.from_height(h, sex=sex, name=f"SIM{i + 1}"))
    return out


def ab_subject(subject: Subject) -> Subject:
    """The subject with ``side`` the arm of the AB trials (the sound arm of a case study)."""
    side = subject.trial_side("AB")
    return subject if side == subject.side else dataclasses.replace(subject, side=side)


def resolve_model(model: PopulationModel | str | os.PathLike | None) -> PopulationModel | None:
    """The :class:`planners.population.PopulationModel` meant by ``model``: ``"default"`` (the
    shipped one), a path to a model JSON, a model, or ``None`` (idealised users, no model)."""
    if model is None or isinstance(model, PopulationModel):
        return model
    if isinstance(model, str) and model == "default":
        return default_model()
    if isinstance(model, (str, os.PathLike)):
        return PopulationModel.load(Path(model))
    raise PlannerError(f"model: expected 'default', a model JSON path, a PopulationModel or None, got {model!r}")


def population_subjects(model: PopulationModel | str | os.PathLike | None, n: int, seed: int = 0
                        ) -> tuple[list[Subject], list[UserParameters]]:
    """``n`` virtual subjects drawn from the population ``model`` (:func:`resolve_model`):
    anthropometrics and behaviour (:meth:`planners.population.PopulationModel.sample`), named
    ``SIM1..SIMn``, seeded from ``seed`` as :func:`planners.experiment.run_experiment` does."""
    population = resolve_model(model)
    if population is None:
        raise PlannerError("population: sampling virtual subjects needs a population model, got None")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise PlannerError(f"population: expected an integer >= 1, got {n!r}")
    drawn = population.sample(int(n), np.random.default_rng([int(seed), 0xC0FFEE]))
    return [s for s, _ in drawn], [u for _, u in drawn]


__all__ = ["HEIGHT_RANGE", "ab_subject", "population_subjects", "resolve_model", "sample_subjects"]
