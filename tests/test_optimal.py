"""Optimal reach (CasADi Opti + ipopt) under the task-space synergy."""

from __future__ import annotations

import numpy as np
import pytest

from planners.optimal import SymbolicChain, optimal_reach, resimulate
from planners.targets import target_position
from planners.ts_user import ts_reach
from toolkit.arm.model import ArmModel
from toolkit.arm.prosthesis import PAPER_ELBOW
from toolkit.arm.subject import DEFAULT_SUBJECT, Subject
from toolkit.errors import PlannerError
from toolkit.synergy.interfaces import TaskSpaceSynergy


@pytest.fixture(scope="module")
def model():
    return ArmModel.from_subject(DEFAULT_SUBJECT, PAPER_ELBOW)


@pytest.mark.parametrize("subject", [DEFAULT_SUBJECT, Subject.from_height(1.6, sex="female", side="left")])
def test_symbolic_chain_matches_pinocchio_on_random_configurations(subject):
    model = ArmModel.from_subject(subject, PAPER_ELBOW)
    chain = SymbolicChain(model)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = model.random_q(rng)
        fk = chain(q)
        for f in chain.frames:
            placement = model.frame_placement(q, f)
            assert np.allclose(np.array(fk[f][0]).ravel(), placement.translation, atol=1e-12)
            assert np.allclose(np.array(fk[f][1]), placement.rotation, atol=1e-12)


def _line_deviation(model, q):
    h0 = model.position_in_reference(q[0], "hand")
    line = h0 / np.linalg.norm(h0)
    return max(
        np.linalg.norm(h - (h @ line) * line) for h in (model.position_in_reference(qk, "hand") for qk in q)
    )


@pytest.mark.parametrize("name", ["far", "mid"])
def test_optimal_ts_reach_holds_when_resimulated_and_moves_the_trunk_no_more_than_the_heuristic_user(
    model, name
):
    target = target_position(DEFAULT_SUBJECT, name)
    heuristic = ts_reach(model, TaskSpaceSynergy(DEFAULT_SUBJECT, PAPER_ELBOW, 1 / 90), target, name)
    opt = optimal_reach(model, target, init=heuristic)
    assert opt.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert all(model.within_limits(q, tol=1e-6) for q in opt.q)
    # Re-simulation through the toolkit's TaskSpaceSynergy object.
    sim = resimulate(model, opt, DEFAULT_SUBJECT, PAPER_ELBOW)
    assert sim.enable[1:].all()
    assert np.linalg.norm(model.hand_position(sim.q[-1]) - target) < 0.01
    assert _line_deviation(model, sim.q) < 0.005

    def travel(q, frame):
        return np.linalg.norm(model.frame_position(q[-1], frame) - model.frame_position(q[0], frame))

    # Trunk displacement = C7 travel (the paper's upper-body metric); the acromion too where the
    # heuristic user ends on the target (on Mid it stops up to 1 cm short, so moves less).
    assert travel(sim.q, "c7") <= travel(heuristic.q, "c7") + 1e-3
    if name == "far":
        assert travel(sim.q, "acromion") <= travel(heuristic.q, "acromion") + 1e-3
    if name == "far":
        assert opt.c7_displacement > 0.05  # the trunk is still needed: the arm alone cannot reach


def test_optimal_reach_rejects_unknown_interface_and_bad_sizes(model):
    target = target_position(DEFAULT_SUBJECT, "high")
    with pytest.raises(PlannerError, match="interface: 'EP' is not one of TS"):
        optimal_reach(model, target, interface="EP")
    with pytest.raises(PlannerError, match="n: expected an integer >= 6"):
        optimal_reach(model, target, n=2)
    with pytest.raises(PlannerError, match="3 finite"):
        optimal_reach(model, [1.0, np.inf, 0.0])
