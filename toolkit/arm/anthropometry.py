"""Segment parameters of the human arm and trunk as fractions of height and body mass.

Segment lengths, masses, centre-of-mass positions and radii of gyration are de Leva (1996),
"Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters", J. Biomech. 29(9),
Table 4 (lengths in ``method.md`` section 7 as fractions of height). Trunk landmark heights
(hip, acromion, C7, biacromial width) are Drillis & Contini (1966) fractions of height, which
de Leva does not give; they only place the trunk and the trackers, not the synergy lengths.
"""

from __future__ import annotations

from dataclasses import dataclass

SEXES = ("male", "female")


@dataclass(frozen=True)
class SegmentRatios:
    """One segment: length / height, mass / body mass, CoM / length from proximal end,
    radii of gyration / length (sagittal, transverse, longitudinal)."""

    length: float
    mass: float
    com: float
    r_sagittal: float
    r_transverse: float
    r_longitudinal: float


# de Leva 1996, Table 4 (lengths from method.md section 7).
DE_LEVA: dict[str, dict[str, SegmentRatios]] = {
    "male": {
        "upper_arm": SegmentRatios(0.1618, 0.0271, 0.5772, 0.285, 0.269, 0.158),
        "forearm": SegmentRatios(0.1545, 0.0162, 0.4574, 0.276, 0.265, 0.121),
        "hand": SegmentRatios(0.1079, 0.0061, 0.7900, 0.628, 0.513, 0.401),
        "trunk": SegmentRatios(0.3155, 0.4346, 0.5138, 0.328, 0.306, 0.169),
    },
    "female": {
        "upper_arm": SegmentRatios(0.1586, 0.0255, 0.5754, 0.278, 0.260, 0.148),
        "forearm": SegmentRatios(0.1523, 0.0138, 0.4559, 0.261, 0.257, 0.094),
        "hand": SegmentRatios(0.0980, 0.0056, 0.7474, 0.531, 0.454, 0.335),
        "trunk": SegmentRatios(0.3012, 0.4257, 0.4964, 0.307, 0.292, 0.147),
    },
}

# Drillis & Contini (1966) landmark heights / widths as fractions of standing height.
HIP_HEIGHT = 0.530  # hip joint centre (trunk flexion / lateral bend pivot)
ACROMION_HEIGHT = 0.818  # shoulder (acromion) height
C7_HEIGHT = 0.845  # C7 spinous process
BIACROMIAL_WIDTH = 0.259
# Glenohumeral joint centre below the acromion and C7 behind the shoulder centre.
# Not in either table; chosen to match the S1 tracker layout of the shared data within ~2 cm.
SHOULDER_BELOW_ACROMION = 0.024
C7_BEHIND_SHOULDER = 0.060

# Default body mass when none is measured: body-mass index 22 kg/m^2 (mid normal range).
DEFAULT_BMI = 22.0
# Sternoclavicular (SC) joint centre, the pivot of the shoulder girdle, relative to the
# glenohumeral centre (fractions of height): at the top of the sternum, 0.015 h from the mid-line,
# 0.03 h in front of the glenohumeral centre and 0.01 h below the acromion. Approximations (no
# table gives them): they make the SC-to-shoulder lever 0.12 h (21 cm at 1.75 m; clavicle ~15 cm
# plus the scapula's glenoid offset) and put the clavicle ~15 deg behind the frontal plane,
# as it lies (about 20 deg, Neumann 2010, Kinesiology of the Musculoskeletal System, ch. 5).
SC_FROM_MIDLINE = 0.015
SC_IN_FRONT_OF_SHOULDER = 0.03
SC_BELOW_ACROMION = 0.01
