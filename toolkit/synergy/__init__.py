"""Synergies that map measured user-joint motion to prosthetic joint motion.

- ``toolkit.synergy.planar``: the paper's closed form in the direction-of-motion frame {D}.
- ``toolkit.synergy.general``: the same constraint on any Pinocchio model (frame Jacobians).
- ``toolkit.synergy.symbolic``: the CasADi formulation (symbolic kinematics, QP with limits).
- ``toolkit.synergy.codegen``: C source + header of the closed-form step (one prosthetic joint).
"""
