"""Measurements are checked, never clamped: wrong types and implausible values raise
SynergyInputError naming the field, and no non-finite value ever enters an interface's state."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from toolkit.arm.joints import ANGLE_LIMIT
from toolkit.arm.prosthesis import PAPER_ELBOW
from toolkit.arm.subject import DEFAULT_SUBJECT
from toolkit.errors import SynergyInputError
from toolkit.synergy.interfaces import (
    ELBOW_TOLERANCE,
    EMGProportional,
    JointSpaceSynergy,
    Measurement,
    TaskSpaceSynergy,
)

OK = dict(button=False, q_s=-1.0, qd_s=0.2, q_e=1.5, emg_a=10.0, emg_b=30.0)
BAD_TYPES = [None, "1.0", b"1", np.array([1.0, 2.0]), [1.0], complex(1, 1), True]
NON_FINITE = [math.nan, math.inf, -math.inf]


def engaged(cls):
    iface = cls(DEFAULT_SUBJECT, PAPER_ELBOW, 1 / 90)
    iface.step(Measurement(**{**OK, "button": True}))
    iface.step(Measurement(**OK))
    assert iface.enabled
    return iface


@pytest.mark.parametrize("field", ["q_s", "qd_s", "q_e", "emg_a", "emg_b"])
@pytest.mark.parametrize("value", BAD_TYPES + NON_FINITE, ids=repr)
def test_a_measurement_refuses_wrong_types_and_non_finite_values_by_field(field, value):
    with pytest.raises(SynergyInputError, match=rf"Measurement\.{field}: "):
        Measurement(**{**OK, field: value})


@pytest.mark.parametrize("field, value", [("q_s", 7.0), ("q_e", -6.5), ("emg_a", -0.5), ("emg_b", 100.5),
                                          ("emg_a", 1e6)])
def test_a_measurement_refuses_implausible_values(field, value):
    with pytest.raises(SynergyInputError, match=rf"Measurement\.{field}: .*outside the accepted range"):
        Measurement(**{**OK, field: value})


@pytest.mark.parametrize("button", ["yes", None, 1.0, np.array([True])], ids=repr)
def test_the_button_must_be_a_bool(button):
    with pytest.raises(SynergyInputError, match="Measurement.button: expected a bool"):
        Measurement(**{**OK, "button": button})


def test_numpy_scalars_and_bools_are_accepted():
    m = Measurement(button=np.bool_(True), q_s=np.float64(-1.0), qd_s=np.float32(0.1), q_e=np.array(1.5),
                    emg_a=3, emg_b=np.int64(4))
    assert m.button is True
    iface = TaskSpaceSynergy(DEFAULT_SUBJECT, PAPER_ELBOW, 1 / 90)
    assert math.isfinite(iface.step(m)) and iface.enabled


@pytest.mark.parametrize("cls, field", [(TaskSpaceSynergy, "q_s"), (TaskSpaceSynergy, "qd_s"),
                                        (TaskSpaceSynergy, "q_e"), (JointSpaceSynergy, "qd_s"),
                                        (EMGProportional, "emg_a"), (EMGProportional, "emg_b")])
@pytest.mark.parametrize("value", [None, "0.5", np.array([0.1, 0.2]), math.nan, math.inf], ids=repr)
def test_step_refuses_a_bad_field_set_after_construction_and_keeps_its_state(cls, field, value):
    iface = engaged(cls)
    before = (iface.reference, iface.enabled, iface.limited, iface.saturated)
    m = Measurement(**OK)
    setattr(m, field, value)  # the fields are mutable: step checks them again
    with pytest.raises(SynergyInputError, match=rf"Measurement\.{field}: "):
        iface.step(m)
    assert (iface.reference, iface.enabled, iface.limited, iface.saturated) == before


def test_measured_elbow_must_lie_in_the_prosthesis_range_within_the_tolerance():
    lo, hi = PAPER_ELBOW.elbow_min, PAPER_ELBOW.elbow_max
    iface = engaged(TaskSpaceSynergy)
    for q_e in (lo - 0.9 * ELBOW_TOLERANCE, hi + 0.9 * ELBOW_TOLERANCE):  # a hinge overshoots a little
        assert math.isfinite(iface.step(Measurement(**{**OK, "q_e": q_e})))
    for q_e in (lo - 1.1 * ELBOW_TOLERANCE, hi + 1.1 * ELBOW_TOLERANCE):
        with pytest.raises(SynergyInputError, match="Measurement.q_e: .*outside the prosthesis range"):
            iface.step(Measurement(**{**OK, "q_e": q_e}))
    # JS and EP do not read q_e: any plausible angle is fine for them
    assert math.isfinite(engaged(JointSpaceSynergy).step(Measurement(**{**OK, "q_e": 0.0})))


@given(st.sampled_from([TaskSpaceSynergy, JointSpaceSynergy, EMGProportional]),
       st.lists(st.tuples(st.booleans(), st.floats(allow_nan=True, allow_infinity=True, width=64),
                          st.floats(-1e300, 1e300), st.floats(-10, 10), st.floats(-20, 120)),
                min_size=1, max_size=30))
def test_no_non_finite_value_ever_enters_an_interface_state(cls, samples):
    iface = cls(DEFAULT_SUBJECT, PAPER_ELBOW, 1 / 90)
    for button, q_s, qd_s, q_e, emg in samples:
        try:
            m = Measurement(button=button, q_s=q_s, qd_s=qd_s, q_e=q_e, emg_a=emg, emg_b=100 - emg)
            ref = iface.step(m)
        except SynergyInputError:
            continue
        assert math.isfinite(ref) and PAPER_ELBOW.elbow_min <= ref <= PAPER_ELBOW.elbow_max
        for name in ("reference", "alpha", "_y", "activation"):
            value = getattr(iface, name, 0.0)
            assert value is None or math.isfinite(value), name
        assert abs(m.q_s) <= ANGLE_LIMIT


@pytest.mark.parametrize("args", [(None, PAPER_ELBOW, 0.01), ("S1", PAPER_ELBOW, 0.01), (DEFAULT_SUBJECT, None, 0.01),
                                  (DEFAULT_SUBJECT, PAPER_ELBOW, "0.01"), (DEFAULT_SUBJECT, PAPER_ELBOW, None),
                                  (DEFAULT_SUBJECT, PAPER_ELBOW, math.nan)], ids=repr)
def test_interfaces_refuse_wrong_construction_arguments(args):
    for cls in (TaskSpaceSynergy, JointSpaceSynergy, EMGProportional):
        with pytest.raises(SynergyInputError):
            cls(*args)
