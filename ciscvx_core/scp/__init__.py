"""The SCP loop of CI-SCvx (paper Sec. V): ``init`` / ``step`` / ``solve`` and Algorithm 1."""
from .chain import chain, renumbered
from .homotopy import (BISECT, HOLD, SHRINK, DeltaUpdate, HomotopyHistory, next_delta,
                       run_scripted, should_continue)
from .loop import (Linearization, ScpProblem, ScpState, cancel, init, result, solve, step)
from .recorder import RecordedLinearization, RecordingProblem
from .result import IterationRecord, ScpResult

__all__ = [
    'ScpProblem', 'Linearization', 'ScpState', 'init', 'step', 'solve', 'cancel', 'result',
    'IterationRecord', 'ScpResult', 'HomotopyHistory', 'DeltaUpdate',
    'next_delta', 'should_continue', 'run_scripted', 'BISECT', 'HOLD', 'SHRINK',
    'RecordingProblem', 'RecordedLinearization', 'chain', 'renumbered',
]
