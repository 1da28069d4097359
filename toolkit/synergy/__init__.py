"""Synergies that map measured user-joint motion to prosthetic joint motion, and the online interfaces.

- ``toolkit.synergy.planar``: the paper's closed form in the direction-of-motion frame {D}.
- ``toolkit.synergy.general``: the same constraint on any Pinocchio model (frame Jacobians).
- ``toolkit.synergy.symbolic``: the CasADi formulation (symbolic kinematics, QP with limits).
- ``toolkit.synergy.codegen``: C source + header of the closed-form step (one prosthetic joint).
- ``toolkit.synergy.interfaces``: the online TS, JS and EP interfaces of a 90 Hz loop.
- ``toolkit.synergy.verify``: the synergy checked on a published human model.

May import: :mod:`toolkit.arm` and the layers below it (``errors``, ``protocol``, ``runtime``, ``io``).
"""
