"""The arm: a subject's measurements, the prosthesis, the URDF and the Pinocchio model.

Owns :mod:`~toolkit.arm.anthropometry` (de Leva's segment tables), :mod:`~toolkit.arm.subject`
(a person's measurements, from height or a VRProEP ``userInfo.json``), :mod:`~toolkit.arm.prosthesis`
(elbow and wrist limits and masses), :mod:`~toolkit.arm.urdf` (the per-subject URDF),
:mod:`~toolkit.arm.loading` (a URDF into a Pinocchio model and geometry, meshes resolved),
:mod:`~toolkit.arm.girdle` (the shoulder girdle's joints, limits and coupling to arm elevation),
:mod:`~toolkit.arm.joints` (joint names, groups, limits, the girdle's coupling and the check of ``q``),
:mod:`~toolkit.arm.kinematic_tree` (placements and joint axes along a whole trajectory),
:mod:`~toolkit.arm.relative_pass` (one frame relative to another on a reduced model),
:mod:`~toolkit.arm.clearance` (distances of the prosthesis from the rest of the body),
:mod:`~toolkit.arm.model` (:class:`ArmModel`, kinematics on Pinocchio), :mod:`~toolkit.arm.frames`
(the direction-of-motion frame {D}), :mod:`~toolkit.arm.human_description` (a published human
model as a second source) and :mod:`~toolkit.arm.validation` (the value objects' range checks).

May import: :mod:`toolkit.errors`, :mod:`toolkit.protocol`, :mod:`toolkit.runtime`, :mod:`toolkit.io`.
Inside, data flows anthropometry -> subject -> prosthesis -> girdle -> urdf -> (loading, joints,
kinematic_tree, relative_pass, clearance) -> model.
"""
