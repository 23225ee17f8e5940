"""A recording :class:`~.loop.ScpProblem`: forwards to a real problem and keeps every
linearization the loop asked for (the benchmarks re-solve the recorded subproblems)."""
from typing import NamedTuple

import numpy as np

from .loop import Linearization


class RecordedLinearization(NamedTuple):
    """One call of ``linearize``: the point zbar (n,) (a copy), the trust-region delta and the
    :class:`~.loop.Linearization` returned for them."""

    zbar: np.ndarray
    delta: float
    linearization: Linearization


class RecordingProblem:
    """An ``ScpProblem`` that forwards to ``problem`` and appends each linearization to
    :attr:`log`, in call order (one per SCP iteration: ``scp.step`` linearizes once).

    Attributes other than ``layout``, ``linearize``, ``subproblem`` and ``log`` are read from
    the wrapped problem, so the recorder stands in for it (``initial_guess``, ``groups`` ...).
    """

    def __init__(self, problem):
        self.problem = problem
        self.layout = problem.layout
        self.log = []                        # [RecordedLinearization]

    def subproblem(self):
        return self.problem.subproblem()

    def linearize(self, zbar, delta):
        lin = self.problem.linearize(zbar, delta)
        self.log.append(RecordedLinearization(np.array(zbar), float(delta), lin))
        return lin

    def __getattr__(self, name):
        if name == 'problem':                # not set yet (e.g. during unpickling)
            raise AttributeError(name)
        return getattr(self.problem, name)
