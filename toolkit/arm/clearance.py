"""Clearance of the prosthesis from the rest of the body: signed distances between the collision
pairs of an :class:`~toolkit.arm.model.ArmModel` (Pinocchio on coal shapes), at one configuration
or the smallest along a trajectory.

:class:`ClearanceQueries` owns the queries' Pinocchio data (the arm's own ``data`` is left
alone); :meth:`ArmModel.clearance <toolkit.arm.model.ArmModel.clearance>` and
:meth:`ArmModel.min_clearance <toolkit.arm.model.ArmModel.min_clearance>` are the entry points.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

GJK_TOLERANCE = 1e-9
"""Convergence tolerance (m) of coal's GJK in :meth:`ArmModel.clearance` (coal's default: 1e-6)."""
CLEARANCE_MARGIN = 1e-5
"""Distance (m) within which :meth:`ArmModel.min_clearance` treats a pair as the closest (well
above the computed distances' errors, ~1e-7 m for penetrating pairs), so that a pair is skipped
only where it is certain to be farther."""


@dataclass(frozen=True)
class Clearance:
    """Result of :meth:`ArmModel.clearance`: ``distance`` (m, < 0 when penetrating), the two
    geometry objects (``prosthetic``, ``body``), their nearest points (world frame, m) and the
    hand's own distance."""

    distance: float
    prosthetic: str
    body: str
    point_prosthetic: np.ndarray
    point_body: np.ndarray
    hand_distance: float = float("nan")
    """Smallest distance of the hand's own geometry (the body carrying the ``hand`` frame) from
    the rest of the body, m; negative: the hand is inside the body. NaN when it has none."""

    @property
    def hand_enters_body(self) -> bool:
        return bool(self.hand_distance < 0.0)

    @property
    def pair(self) -> tuple[str, str]:
        return self.prosthetic, self.body


def _clearance_of(geom: pin.GeometryModel, k: int, res: pin.DistanceResult, hand: float) -> Clearance:
    """The :class:`Clearance` of collision pair ``k`` from its distance result ``res``, with the
    hand distance ``hand`` (inf: no hand pairs, reported as NaN)."""
    pair = geom.collisionPairs[k]
    return Clearance(float(res.min_distance), geom.geometryObjects[pair.first].name,
                     geom.geometryObjects[pair.second].name, np.array(res.getNearestPoint1()),
                     np.array(res.getNearestPoint2()), float(hand) if hand < math.inf else float("nan"))


def _distance_data(geom: pin.GeometryModel) -> pin.GeometryData:
    """``GeometryData`` for distance queries at :data:`GJK_TOLERANCE` (coal's default 1e-6 m left
    repeated queries of a cylinder pair 5e-7 m apart), with coal's GJK warm start off: Pinocchio's
    ``GeometryData`` starts each query from the previous query's separating direction, so a
    distance (to ~1e-8 m for penetrating pairs) depended on which configurations were queried
    before on that model. Off, a clearance depends on ``q`` alone."""
    data = pin.GeometryData(geom)
    requests = data.distanceRequests  # index it: iterating the binding yields copies
    with warnings.catch_warnings():  # coal 3 marks the flag deprecated; it is still what it reads
        warnings.simplefilter("ignore", DeprecationWarning)
        for k in range(len(requests)):
            requests[k].gjk_tolerance = GJK_TOLERANCE
            requests[k].enable_cached_gjk_guess = False
            requests[k].gjk_initial_guess = type(requests[k].gjk_initial_guess).DefaultGuess
    return data


class ClearanceQueries:
    """Distance queries on ``geom``, a collision ``GeometryModel`` of ``model`` whose pairs are each
    a prosthetic object (ids ``prosthetic``) and one of the rest of the body; ``hand_frame`` is the
    Pinocchio id of the ``hand`` frame. Pinocchio and geometry data of its own (distance requests
    as :func:`_distance_data` sets them)."""

    def __init__(self, model: pin.Model, geom: pin.GeometryModel, prosthetic: list[int], hand_frame: int) -> None:
        self.model = model
        self.geom = geom
        self._prosthetic = prosthetic
        self._hand_frame = hand_frame
        self._gdata = _distance_data(geom)
        self._pdata = model.createData()
        self._hand: list[int] | None = None
        self._weight_rows: tuple[np.ndarray, list[int]] | None = None

    def at(self, q: np.ndarray) -> Clearance:
        """The smallest clearance at ``q`` (nq,), validated by the caller (``computeDistances``)."""
        geom, gdata = self.geom, self._gdata
        k = int(pin.computeDistances(self.model, self._pdata, geom, gdata, q))
        results = gdata.distanceResults  # a live reference; indexing is cheap, iterating copies
        hand = [results[i].min_distance for i in self.hand_pairs()]
        return _clearance_of(geom, k, results[k], min(hand) if hand else math.inf)

    def hand_pairs(self) -> list[int]:
        """Indices of the collision pairs whose prosthetic object hangs on the hand: the nearest
        link, from the ``hand`` frame up, that carries prosthetic geometry."""
        if self._hand is None:
            geom = self.geom
            carriers = {geom.geometryObjects[k].parentFrame for k in self._prosthetic}
            f = self._hand_frame
            while f not in carriers and f != 0:
                f = self.model.frames[f].parentFrame
            self._hand = [k for k, p in enumerate(geom.collisionPairs)
                          if geom.geometryObjects[p.first].parentFrame == f]
        return self._hand

    def pair_weights(self) -> np.ndarray:
        """(n_pairs, nv) m/rad: for each collision pair and joint, an upper bound on how fast the
        pair's distance changes per rad of that joint: how far from the joint the object it moves
        reaches (the chain from the joint to the object plus the object's bounding radius), zero
        when the joint moves both objects or neither (a common rigid motion keeps the distance)."""
        geom, m = self.geom, self.model
        offset = [float(np.linalg.norm(p.translation)) for p in m.jointPlacements]
        reach: dict[int, dict[int, float]] = {}  # geometry id -> {joint id: farthest point of the object}
        for k in set(p.first for p in geom.collisionPairs) | set(p.second for p in geom.collisionPairs):
            obj = geom.geometryObjects[k]
            obj.geometry.computeLocalAABB()
            r = (float(np.linalg.norm(obj.placement.translation))
                 + float(np.linalg.norm(obj.geometry.aabb_center)) + obj.geometry.aabb_radius)
            reach[k], j = {}, obj.parentJoint
            while j > 0:  # joint j moves the object at distance <= r
                reach[k][j] = r
                r += offset[j]
                j = m.parents[j]
        w = np.zeros((len(geom.collisionPairs), m.nv))
        for row, pair in zip(w, geom.collisionPairs, strict=True):
            a, b = reach[pair.first], reach[pair.second]
            for j in a.keys() ^ b.keys():
                row[m.joints[j].idx_v] = a.get(j, 0.0) + b.get(j, 0.0)
        return w

    def smallest_along(self, q: np.ndarray) -> tuple[int, Clearance]:
        """Sample index and :class:`Clearance` of the smallest clearance along ``q`` (N, nq) rad,
        finite, validated by the caller; its ``hand_distance`` is the smallest over the trajectory.

        Exact at the samples, without computing every pair at every sample: from sample i to j a
        pair's distance changes by at most ``b_j - b_i``, ``b`` the running sum of
        ``|q_k+1 - q_k| . w`` (:meth:`pair_weights`), so between two samples where it is known
        it is at least the mean of the two minus half that change. Every pair is computed at the
        first and last samples; a stretch is then halved, computing the pairs at its middle sample,
        as long as one of its pairs could come within :data:`CLEARANCE_MARGIN` of the smallest
        distance found so far (of the smallest hand distance, for the hand's pairs). A run of
        equal samples counts as its first (it has its distances): ties go to the first sample,
        then the first pair.
        """
        step = np.abs(np.diff(q, axis=0))
        moved = np.count_nonzero(step, axis=1) > 0
        first = np.concatenate([[0], np.flatnonzero(moved) + 1])  # of each run of equal samples
        q, step = q[first], step[moved]  # (the steps between runs: those between their first samples)
        geom = self.geom
        if self._weight_rows is None:  # pairs share a few weight rows
            unique, inverse = np.unique(self.pair_weights(), axis=0, return_inverse=True)
            self._weight_rows = unique, inverse.ravel().tolist()
        rows, row_of = self._weight_rows
        running = np.zeros((rows.shape[0], q.shape[0]))
        np.cumsum(rows.dot(step.T), axis=1, out=running[:, 1:])
        cumulative = running.tolist()
        bounds = [cumulative[r] for r in row_of]
        gdata, pdata = self._gdata, self._pdata
        model, place, distance = self.model, pin.updateGeometryPlacements, pin.computeDistance
        hand = set(self.hand_pairs())
        n, n_pairs = q.shape[0], len(bounds)
        on_hand = [k in hand for k in range(n_pairs)]
        known: dict[int, dict[int, float]] = {}  # sample -> {pair: distance} where computed
        # The smallest distance so far, its sample and pair (the first sample, then the first
        # pair, on a tie), and the smallest hand distance so far.
        found: list[float] = [math.inf, 0, 0, math.inf]

        def compute(i: int, pairs: list[int]) -> None:
            place(model, pdata, geom, gdata, q[i])
            row = known.setdefault(i, {})
            for k in pairs:
                row[k] = x = distance(geom, gdata, k).min_distance
                if x < found[0] or x == found[0] and (i, k) < (found[1], found[2]):
                    found[:3] = x, i, k
                if on_hand[k] and x < found[3]:
                    found[3] = x

        everything = list(range(n_pairs))
        compute(0, everything)
        stretches = []
        if n > 1:
            compute(n - 1, everything)
            stretches.append((0, n - 1, everything))
        margin = CLEARANCE_MARGIN
        while stretches:
            halves = []
            for i, j, pairs in stretches:
                if j - i < 2:  # no sample inside
                    continue
                di, dj, best, best_hand = known[i], known[j], found[0] + margin, found[3] + margin
                keep = [k for k in pairs if 0.5 * (di[k] + dj[k] - (bounds[k][j] - bounds[k][i]))
                        <= (best_hand if on_hand[k] else best)]
                if keep:
                    m = (i + j) // 2
                    compute(m, keep)
                    halves += [(i, m, keep), (m, j, keep)]
            stretches = halves
        _, best_i, best_k, best_hand = found
        # The pair and its nearest points where the smallest distance was found (computed again there).
        place(model, pdata, geom, gdata, q[best_i])
        return int(first[int(best_i)]), _clearance_of(geom, int(best_k), distance(geom, gdata, int(best_k)),
                                                      best_hand)
