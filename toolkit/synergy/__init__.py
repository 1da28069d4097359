"""Synergies that map measured user-joint motion to prosthetic joint motion, and the online interfaces.

- ``toolkit.synergy.planar``: the paper's closed form in the direction-of-motion frame {D}.
- ``toolkit.synergy.general``: the same constraint on any Pinocchio model (frame Jacobians):
  ``GeneralSynergy``, its set-up, reach line and one-joint step.
- ``toolkit.synergy.redundant``: the general synergy's step for 2-3 prosthetic joints and its
  secondary objective in the null space.
- ``toolkit.synergy.bounded_qp``: the exact bounded least squares, small QP and null space solvers.
- ``toolkit.synergy.step_limits``: the prosthetic bounds over one step and ``SynergyStep``.
- ``toolkit.synergy.reach_line``: reach directions and targets in {R}.
- ``toolkit.synergy.symbolic``: the CasADi formulation (symbolic kinematics, QP with limits).
- ``toolkit.synergy.codegen``: C source + header of the closed-form step (one prosthetic joint).
- ``toolkit.synergy.interfaces``: the online TS, JS and EP interfaces of a 90 Hz loop.
- ``toolkit.synergy.verify``: the synergy checked on a published human model.

May import: :mod:`toolkit.arm` and the layers below it (``errors``, ``protocol``, ``runtime``, ``io``).
Inside, data flows reach_line, step_limits, bounded_qp -> redundant -> general.
"""
