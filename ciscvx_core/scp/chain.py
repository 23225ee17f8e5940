"""Two SCP runs reported as one: a second run started from the first one's iterate.

The mode-fixed refinement (``pipeline.solve``) is such a second run: Algorithm 1 first, then a
fixed-δ run from its converged iterate. A caller sees one iteration count, one history numbered
1 … n₁ + n₂, one set of phase times and one status.
"""
import dataclasses
from typing import Callable, Optional

from ..outcome import Outcome
from .result import IterationRecord, ScpResult


def renumbered(callback: Optional[Callable[[IterationRecord], None]], offset: int):
    """``callback`` for the records of a second run: each record's ``iteration`` is shifted by
    ``offset`` (the first run's iteration count) before it is passed on. None stays None."""
    if callback is None:
        return None

    def shifted(rec: IterationRecord):
        callback(dataclasses.replace(rec, iteration=rec.iteration + offset))
    return shifted


def chain(first: ScpResult, second: ScpResult, used: bool,
          label: str = 'second run') -> ScpResult:
    """One :class:`ScpResult` of ``first`` followed by ``second`` (started from ``first.z``).

    * ``iterations``, ``solve_time_s`` and every phase of ``phase_ms`` are summed (a phase that
      only one run has keeps its value); ``history`` is ``first``'s records, then ``second``'s
      numbered on from ``first.iterations`` (record k of ``second``, 0-based, becomes
      iteration n₁ + k + 1; for a run started afresh that is its own iteration shifted by n₁).
    * ``used``: ``second``'s iterate replaces ``first``'s. The iterate ``z``, ``delta``,
      ``J_px``, ``J_ep``, ``cost`` and ``best_iteration`` (shifted) are those of the run that
      is used.
    * status: ``CANCELED`` when ``second`` was canceled (a cancel always wins), else
      ``first``'s status. Message: ``second``'s when its cancel set the status;
      ``'<first's>; <label> <second's>'`` when ``second`` is used; else ``first``'s.
    """
    n1 = first.iterations
    cancel = second.status == Outcome.CANCELED
    status = second.status if cancel else first.status
    message = second.message if status != first.status else first.message
    if used:
        message = f'{first.message}; {label} {second.message}'
    phase = {k: first.phase_ms.get(k, 0.0) + second.phase_ms.get(k, 0.0)
             for k in set(first.phase_ms) | set(second.phase_ms)}
    history = list(first.history) + [dataclasses.replace(r, iteration=n1 + k + 1)
                                     for k, r in enumerate(second.history)]
    base = second if used else first
    return dataclasses.replace(
        base, status=status, message=message, iterations=n1 + second.iterations,
        history=history, solve_time_s=first.solve_time_s + second.solve_time_s,
        phase_ms=phase,
        best_iteration=(second.best_iteration + n1) if used else first.best_iteration)
