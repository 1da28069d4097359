"""One virtual user's parameters: what a calibrated user brings to its reaches (the fitted laws,
spreads and hinge of :data:`planners.population.PARAMETERS`, its shoulder girdle's coupling and the
recordings' ranges its draws stay within); :class:`planners.population.PopulationModel` gives them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from toolkit.arm.girdle import GirdleCoupling

MIN_LOG_SD = 0.05
"""Smallest within-cell s.d. of log C7 a user's spread law gives (the recorded Far cells: 0.08-0.12)."""


@dataclass
class UserParameters:
    """One virtual user's behaviour: ``modalities[m][name]`` (:data:`planners.population.PARAMETERS`), ``hinge`` and the
    coupling of its shoulder ``girdle`` (None: the literature's, :data:`toolkit.arm.girdle.LITERATURE`)."""

    modalities: dict[str, dict[str, float]]
    hinge: dict[str, float]
    girdle: GirdleCoupling | None = None
    ranges: dict[str, dict[str, dict[str, list[float]]]] = field(default_factory=dict)
    """The recordings' range per modality, target and quantity (``"t_f"`` s, ``"c7"`` m):
    :attr:`planners.population.PopulationModel.ranges`."""

    def get(self, modality: str, name: str) -> float:
        return float(self.modalities[modality][name])

    def recorded_range(self, modality: str, target: str | None, quantity: str) -> tuple[float, float] | None:
        """``(lowest, highest)`` recorded ``quantity`` (:data:`planners.population.RANGE_QUANTITIES`) of ``modality``
        on protocol target ``target``, which the per-reach draws stay within; None when the model
        has none (a target outside the protocol, a model without ranges)."""
        r = self.ranges.get(modality, {}).get(target, {}).get(quantity) if target is not None else None
        return (float(r[0]), float(r[1])) if r is not None else None

    def completion_time(self, modality: str, d: float) -> float:
        m = self.modalities[modality]
        return float(m["time_a"] + m["time_b"] * d)

    def c7(self, modality: str, r: float) -> float:
        m = self.modalities[modality]
        return float(m["c7_a"] * math.exp(m["c7_b"] * (r - 1.0)))

    def c7_spread(self, modality: str, r: float, side: str = "upper") -> float:
        """Within-cell spread (a normal's s.d.) of log C7 at ``r`` above the median, ``c7_sd +
        c7_sd_b (r - 1)``, or below it (``side="lower"``: ``c7_sd_low + c7_sd_low_b (r - 1)``, the
        upper one if not fitted), at least :data:`MIN_LOG_SD` (0 if the model has no spread; a
        missing slope is 0)."""
        m = self.modalities[modality]
        key = "c7_sd_low" if side == "lower" and m.get("c7_sd_low") is not None else "c7_sd"
        sd = float(m.get(key) or 0.0) + float(m.get(f"{key}_b") or 0.0) * (r - 1.0)
        return max(sd, MIN_LOG_SD) if m.get(key) else 0.0
