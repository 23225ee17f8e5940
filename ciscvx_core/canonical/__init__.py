"""Generic convex-subproblem canonicalizer (no CVXPY) feeding Clarabel (paper Secs. V-VI).

Problem-agnostic: variables are named blocks with affine scaling (:mod:`.layout`), constraints
are groups of K instances of r affine rows (:mod:`.constraints`), the assembled conic problem has a
CSC pattern fixed at set-up (:mod:`.assemble`), and :mod:`.clarabel_backend` solves it.
"""
from .assemble import ConvexSubproblem, Objective, SubproblemResult
from .clarabel_backend import SubproblemSettings, SubproblemStatus, map_status
from .constraints import (Bounds, GroupData, LinearEquality, LinearInequality,
                          LinearizedEquality, LinearizedInequality, SecondOrderCone, Term)
from .layout import Block, VariableLayout

__all__ = [
    'Block', 'VariableLayout', 'Term', 'GroupData', 'LinearizedEquality',
    'LinearizedInequality', 'LinearEquality', 'LinearInequality', 'SecondOrderCone', 'Bounds',
    'Objective', 'ConvexSubproblem', 'SubproblemResult', 'SubproblemSettings',
    'SubproblemStatus', 'map_status',
]
