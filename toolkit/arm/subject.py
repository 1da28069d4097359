"""Per-subject measurements of a transhumeral prosthesis user (metres).

``l_u`` is the upper-arm length (shoulder joint centre to elbow) and ``l_l`` the distance from
the elbow to the grasp point, ``forearm_length + hand_length / 2``, as the VR platform of the
original experiment used.

Which arm a trial used (:meth:`Subject.trial_side`): the prosthetic modalities use ``side`` (the
VRProEP ``lefty`` flag); able-bodied (AB) trials use the same arm, except for a case-study
subject (VRProEP ``type`` other than 2, e.g. S16 with a congenital left-forearm limb difference),
whose AB trials use the sound arm, the other side.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from toolkit.arm import anthropometry
from toolkit.arm.validation import finite_in_range, one_of
from toolkit.errors import LogFormatError, SubjectError
from toolkit.io import json_text
from toolkit.io.json_text import JSONLimitError
from toolkit.protocol import MODALITIES

HEIGHT_RANGE = (0.5, 2.5)
SEGMENT_RANGE = (0.05, 0.8)
MASS_RANGE = (10.0, 300.0)
WIDTH_RANGE = (0.02, 0.3)
SIDES = ("right", "left")
ABLE_BODIED_TYPE = 2
"""VRProEP ``userInfo.json`` ``type`` of an able-bodied subject; the published case study has 0."""
MAX_ARM_TO_HEIGHT = 0.6
"""Largest plausible arm length (upper arm + forearm + hand) as a fraction of height; de Leva's
mean is 0.43 (0.16 + 0.15 + 0.11), the recorded subjects 0.40-0.44."""


@dataclass(frozen=True)
class Subject:
    """Measurements of one subject; validated on construction.

    ``side`` is the prosthetic side. ``sex`` selects the de Leva mass and inertia table
    (``None`` uses the male table). ``mass`` is the body mass in kg; ``None`` estimates it
    from height with a body-mass index of 22 kg/m^2 (see ``body_mass``). ``subject_type`` is
    the VRProEP ``type`` (2 able-bodied, 0 the case study; ``None`` unknown, taken as
    able-bodied). The arm (upper arm + forearm + hand) must not exceed ``MAX_ARM_TO_HEIGHT``
    of the height. ``upper_arm_width`` and ``forearm_width`` (m, VRProEP's
    ``upperArmWidth``/``forearmWidth``) are segment diameters; they only size the model's
    geometry (``None``: anthropometric ratios, :mod:`toolkit.arm.urdf`).
    """

    height: float
    upper_arm_length: float
    forearm_length: float
    hand_length: float
    side: str = "right"
    sex: str | None = None
    name: str = "subject"
    mass: float | None = None
    subject_type: int | None = None
    upper_arm_width: float | None = None
    forearm_width: float | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "height", finite_in_range(SubjectError, "height", self.height, *HEIGHT_RANGE, " m"))
        for field in ("upper_arm_length", "forearm_length", "hand_length"):
            value = finite_in_range(SubjectError, field, getattr(self, field), *SEGMENT_RANGE, " m")
            set_(self, field, value)
        arm = self.upper_arm_length + self.forearm_length + self.hand_length
        if arm > MAX_ARM_TO_HEIGHT * self.height:
            raise SubjectError(
                f"upper_arm_length + forearm_length + hand_length: {arm:.3g} m is more than "
                f"{MAX_ARM_TO_HEIGHT:g} x height ({self.height:.3g} m); accepted: an arm of at most "
                f"{MAX_ARM_TO_HEIGHT * self.height:.3g} m"
            )
        one_of(SubjectError, "side", self.side, SIDES)
        one_of(SubjectError, "sex", self.sex, (*anthropometry.SEXES, None))
        if not isinstance(self.name, str) or not self.name.strip() or "/" in self.name:
            raise SubjectError(f"name: expected a non-empty string without '/', got {self.name!r}")
        if self.mass is not None:
            set_(self, "mass", finite_in_range(SubjectError, "mass", self.mass, *MASS_RANGE, " kg"))
        for field in ("upper_arm_width", "forearm_width"):  # segment diameters (m), geometry only
            if getattr(self, field) is not None:
                set_(self, field, finite_in_range(SubjectError, field, getattr(self, field), *WIDTH_RANGE, " m"))
        t = self.subject_type
        if t is not None and (isinstance(t, bool) or not isinstance(t, int) or t < 0):
            raise SubjectError(f"subject_type: expected a VRProEP type (an integer >= 0; 2 able-bodied), got {t!r}")

    @property
    def is_case_study(self) -> bool:
        """True when the VRProEP ``type`` says not able-bodied (the published case study: 0)."""
        return self.subject_type is not None and self.subject_type != ABLE_BODIED_TYPE

    def trial_side(self, modality: str) -> str:
        """The arm (``"right"``/``"left"``) a trial of ``modality`` used: ``side`` for the
        prosthetic modalities (EP, TS, JS) and for able-bodied subjects' AB trials; the other
        (sound) side for a case-study subject's AB trials."""
        if modality not in MODALITIES:
            raise SubjectError(f"modality: {modality!r} is not one of {', '.join(MODALITIES)}")
        if modality == "AB" and self.is_case_study:
            return "left" if self.side == "right" else "right"
        return self.side

    @property
    def l_u(self) -> float:
        """Upper-arm length, shoulder joint centre to elbow (m)."""
        return self.upper_arm_length

    @property
    def l_l(self) -> float:
        """Elbow to grasp point, ``forearm_length + hand_length / 2`` (m)."""
        return self.forearm_length + 0.5 * self.hand_length

    @property
    def body_mass(self) -> float:
        """Body mass in kg: ``mass`` if measured, else ``22 * height**2`` (BMI 22)."""
        return self.mass if self.mass is not None else anthropometry.DEFAULT_BMI * self.height**2

    @property
    def table(self) -> dict[str, anthropometry.SegmentRatios]:
        """The de Leva table for this subject's sex (male when unknown)."""
        return anthropometry.DE_LEVA[self.sex or "male"]

    @classmethod
    def from_height(
        cls, height: float, sex: str = "male", side: str = "right", name: str = "subject", mass=None
    ) -> Subject:
        """Segment lengths from height with de Leva's ratios (``method.md`` section 7)."""
        one_of(SubjectError, "sex", sex, anthropometry.SEXES)
        h = finite_in_range(SubjectError, "height", height, *HEIGHT_RANGE, " m")
        r = anthropometry.DE_LEVA[sex]
        return cls(
            height=h,
            upper_arm_length=r["upper_arm"].length * h,
            forearm_length=r["forearm"].length * h,
            hand_length=r["hand"].length * h,
            side=side,
            sex=sex,
            name=name,
            mass=mass,
        )

    @classmethod
    def from_vrproep(cls, path: str | Path) -> Subject:
        """Read a VRProEP ``userInfo.json``: ``height``, ``upperArmLength``, ``forearmLength``,
        ``handLength`` (m), ``lefty`` (true: the prosthetic side is left), and when present
        ``type`` (2 able-bodied, 0 case study), ``weight`` (measured body mass, kg) and ``id``.
        The subject's name is the folder holding the file when it sits in the data set layout
        ``Raw/<S>/userInfo.json`` (the published set has a ``userInfo.json`` carrying another
        subject's ``id``: the folder is the subject), else ``id``.

        Errors name the file and the field: ``LogFormatError`` for a missing or unreadable
        file, bad JSON, a missing field or a field of the wrong JSON type (a number given as
        a string, ``lefty`` not a boolean); ``SubjectError`` for a value out of range.
        """
        if not isinstance(path, (str, Path)) or (isinstance(path, str) and not path.strip()):
            raise LogFormatError(f"userInfo: expected the path of a userInfo.json file, got {path!r}")
        path = Path(path)
        try:
            info = json_text.loads(path.read_text(encoding="utf-8-sig"))
        except FileNotFoundError:
            raise LogFormatError(f"{path}: userInfo file not found") from None
        except IsADirectoryError:
            raise LogFormatError(f"{path}: is a directory, expected a userInfo.json file") from None
        except OSError as exc:
            raise LogFormatError(f"{path}: cannot read ({exc.strerror})") from None
        except JSONLimitError as exc:
            raise LogFormatError(f"{path}: {exc}") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise LogFormatError(f"{path}: not valid JSON ({exc})") from None
        if not isinstance(info, dict):
            raise LogFormatError(f"{path}: expected a JSON object, got {type(info).__name__}")
        fields = {"height": "height", "upperArmLength": "upper_arm_length",
                  "forearmLength": "forearm_length", "handLength": "hand_length"}
        missing = [key for key in (*fields, "lefty") if key not in info]
        if missing:
            raise LogFormatError(f"{path}: missing field(s) {', '.join(missing)}")

        def number(key: str):
            value = info[key]
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise LogFormatError(f"{path}: field {key} must be a JSON number, got {value!r}")
            return value

        if not isinstance(info["lefty"], bool):
            raise LogFormatError(f"{path}: field lefty must be true or false, got {info['lefty']!r}")
        subject_type = info.get("type")
        if subject_type is not None and (isinstance(subject_type, bool) or not isinstance(subject_type, int)):
            raise LogFormatError(f"{path}: field type must be an integer (2 able-bodied, 0 case study), "
                                 f"got {subject_type!r}")
        # ``weight`` is VRProEP's field; ``mass`` is what earlier toolkit versions wrote.
        masses = {key: number(key) for key in ("weight", "mass") if info.get(key) is not None}
        if len(masses) == 2 and masses["weight"] != masses["mass"]:
            raise LogFormatError(f"{path}: fields weight ({masses['weight']!r}) and mass ({masses['mass']!r}) "
                                 "disagree; give one body mass (kg)")
        sex = info.get("sex")
        if sex is not None and not isinstance(sex, str):
            raise LogFormatError(f"{path}: field sex must be a string, got {sex!r}")
        ident = info.get("id")
        if ident is not None and not isinstance(ident, (str, int)):
            raise LogFormatError(f"{path}: field id must be a string, got {ident!r}")
        folder = path.resolve().parent
        in_layout = folder.parent.name == "Raw" and folder.name
        name = folder.name if in_layout else str(ident or "") or folder.name or "subject"
        try:
            return cls(
                **{ours: number(theirs) for theirs, ours in fields.items()},
                side="left" if info["lefty"] else "right",
                name=name,
                sex=sex,  # not a VRProEP field: written by to_vrproep so simulated subjects round-trip
                mass=next(iter(masses.values()), None),
                subject_type=subject_type,
                # VRProEP fields the synergy does not use; they size the model's geometry.
                upper_arm_width=number("upperArmWidth") if info.get("upperArmWidth") is not None else None,
                forearm_width=number("forearmWidth") if info.get("forearmWidth") is not None else None,
            )
        except SubjectError as exc:
            raise SubjectError(f"{path}: {exc}") from None

    def to_vrproep(self) -> dict:
        """The ``userInfo.json`` content VRProEP would write for this subject (``weight`` and
        ``type`` when set), plus ``sex`` when set (VRProEP ignores it; the toolkit reads it back)."""
        return {
            "id": self.name,
            "height": self.height,
            "upperArmLength": self.upper_arm_length,
            "forearmLength": self.forearm_length,
            "handLength": self.hand_length,
            "lefty": self.side == "left",
        } | ({"sex": self.sex} if self.sex else {}) | ({"weight": self.mass} if self.mass is not None else {}) | (
            {"type": self.subject_type} if self.subject_type is not None else {}) | (
            {"upperArmWidth": self.upper_arm_width} if self.upper_arm_width is not None else {}) | (
            {"forearmWidth": self.forearm_width} if self.forearm_width is not None else {})


DEFAULT_SUBJECT = Subject.from_height(1.75, sex="male", name="default")
"""A 1.75 m male, de Leva lengths, right-side prosthesis: the built-in demo subject."""
