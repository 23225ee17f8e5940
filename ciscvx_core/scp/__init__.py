"""The SCP loop of CI-SCvx (paper Sec. V): ``init`` / ``step`` / ``solve`` and Algorithm 1."""
from .chain import chain, renumbered
from .homotopy import (BISECT, HOLD, SHRINK, DeltaUpdate, HomotopyHistory, next_delta,
                       run_scripted, should_continue)
from .loop import (Linearization, ScpProblem, ScpState, cancel, init, result, resume, run, solve,
                   step, stop_early)
from .profile import (PHASE_NAMES, IterationProfile, PhaseProfile, history_rows,
                      iteration_profile)
from .recorder import RecordedLinearization, RecordingProblem
from .result import IterationRecord, ScpResult

__all__ = [
    'ScpProblem', 'Linearization', 'ScpState', 'init', 'step', 'run', 'solve', 'cancel',
    'result', 'stop_early', 'resume', 'PHASE_NAMES', 'IterationProfile', 'PhaseProfile',
    'iteration_profile', 'history_rows',
    'IterationRecord', 'ScpResult', 'HomotopyHistory', 'DeltaUpdate',
    'next_delta', 'should_continue', 'run_scripted', 'BISECT', 'HOLD', 'SHRINK',
    'RecordingProblem', 'RecordedLinearization', 'chain', 'renumbered',
]
