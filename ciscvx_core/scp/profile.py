"""Where a solve's iterations go: the phases of its SCP history and Algorithm 1's updates.

A solve's history (``IterationRecord``s of Algorithm 1, then of the mode-fixed refinement, as
``pipeline.solve`` chains them) falls into three phases:

* ``descent``: Algorithm 1 while δ_j > δ_min (the subproblem was solved at a δ above δ_min);
* ``tail``: Algorithm 1 at δ_j ≤ δ_min (with ``clamp_delta`` δ stays at δ_min; without it, δ
  may go below), until line 2's criteria on J_px and J_ep hold;
* ``refine``: the fixed-δ run of the mode-fixed refinement (rule ``fixed``).

:func:`iteration_profile` counts the iterations and the seconds (the sum of each iteration's
phase times: linearize, canonicalize, solve, other) of each phase and Algorithm 1's
bisect/hold/shrink updates; :func:`history_rows` is one plain record per iteration with its
phase (``summary.json``'s ``history``).
"""
import math
from dataclasses import dataclass, field

from .homotopy import BISECT, FIXED, HOLD, SHRINK

DESCENT, TAIL, REFINE = 'descent', 'tail', 'refine'
PHASE_NAMES = (DESCENT, TAIL, REFINE)
UPDATE_RULES = (BISECT, HOLD, SHRINK)
#: the per-iteration phase times of an ``IterationRecord`` (``scp.loop.PHASES``)
STEP_PHASES = ('linearize', 'canonicalize', 'solve', 'other')
#: Algorithm 1 ended by line 2's criteria (the literal rule), or by an early stop
END_CRITERIA = 'criteria'


def _at_most(delta, delta_min):
    return delta <= delta_min * (1.0 + 1e-12)


def phases(history, delta_min):
    """The phase of each record of ``history`` (a list, in order): ``refine`` for the rule
    ``fixed``, else ``tail`` when its δ ≤ ``delta_min``, else ``descent``. A record without a
    rule (a failed subproblem, the last of its run) takes the phase of the record before it
    (its δ decides when it is the first)."""
    out = []
    for rec in history:
        if rec.rule == FIXED:
            out.append(REFINE)
        elif not rec.rule and out:
            out.append(out[-1])
        else:
            out.append(TAIL if _at_most(rec.delta, delta_min) else DESCENT)
    return out


def _ms(rec):
    return float(sum(rec.phase_ms.get(p, 0.0) for p in STEP_PHASES))


@dataclass(frozen=True)
class PhaseProfile:
    """One phase: ``iterations``, ``seconds`` (sum of its iterations' phase times) and the
    ``first`` and ``last`` iteration index in it (0 when the phase is empty). When a refinement
    entered early failed and Algorithm 1 went on, the phases interleave and their spans
    overlap."""

    iterations: int = 0
    seconds: float = 0.0
    first: int = 0
    last: int = 0


@dataclass(frozen=True)
class IterationProfile:
    """The phase profile of one solve (``summary.json``'s ``profile``).

    Attributes:
        phases: ``{name: PhaseProfile}`` for each of :data:`PHASE_NAMES`.
        updates: ``{rule: count}`` of Algorithm 1's updates (``bisect``, ``hold``,
            ``shrink``).
        algorithm1_end: how (the last run of) Algorithm 1 ended: ``'criteria'`` (line 2, or
            it did not converge), or the early stop's name (``'modes_stable'``).
        early_stops: ``[{'iteration', 'reason', 'refinement'}]``, one per early stop of
            Algorithm 1: the iteration it stopped at, why, and how the refinement from there
            ended (``converged``, or its failure; then Algorithm 1 went on).
    """

    phases: dict
    updates: dict
    algorithm1_end: str = END_CRITERIA
    early_stops: tuple = field(default=())

    @property
    def iterations_by_phase(self):
        """``{phase: iterations}``."""
        return {name: self.phases[name].iterations for name in PHASE_NAMES}

    def as_dict(self):
        """Plain JSON-ready dict."""
        return dict(
            phases={name: dict(iterations=p.iterations, seconds=p.seconds, first=p.first,
                               last=p.last) for name, p in self.phases.items()},
            updates=dict(self.updates), algorithm1_end=self.algorithm1_end,
            early_stops=[dict(s) for s in self.early_stops])

    def lines(self):
        """Readable lines: one per phase, then the update counts."""
        out = []
        for name in PHASE_NAMES:
            p = self.phases[name]
            span = f' (iterations {p.first}-{p.last})' if p.iterations else ''
            out.append(f'  {name:8s} {p.iterations:6d} iterations {p.seconds:8.2f} s{span}')
        counts = ', '.join(f'{r} {self.updates[r]}' for r in UPDATE_RULES)
        out.append(f'  Algorithm 1 updates: {counts}; ended by {self.algorithm1_end}')
        for s in self.early_stops:
            out.append(f'  early stop at iteration {s["iteration"]}: {s["reason"]}; '
                       f'refinement {s["refinement"]}')
        return out


def iteration_profile(history, delta_min, algorithm1_end=END_CRITERIA, early_stops=()):
    """The :class:`IterationProfile` of ``history`` (``IterationRecord``s, in order) for the
    δ_min of Algorithm 1."""
    labels = phases(history, delta_min)
    acc = {name: [] for name in PHASE_NAMES}
    for rec, label in zip(history, labels):
        acc[label].append(rec)
    prof = {}
    for name, recs in acc.items():
        prof[name] = PhaseProfile(
            iterations=len(recs), seconds=1e-3 * sum(_ms(r) for r in recs),
            first=recs[0].iteration if recs else 0, last=recs[-1].iteration if recs else 0)
    updates = {rule: sum(1 for r in history if r.rule == rule) for rule in UPDATE_RULES}
    return IterationProfile(phases=prof, updates=updates, algorithm1_end=algorithm1_end,
                            early_stops=tuple(dict(s) for s in early_stops))


def _num(v):
    """A finite float, or None (JSON has no NaN)."""
    v = float(v)
    return v if math.isfinite(v) else None


def history_rows(history, delta_min):
    """One dict per record (``summary.json``'s ``history``): ``iteration, phase, delta, rule,
    J_px, J_ep, cost, violation, worst_row, retry`` (``IterationRecord.retry``: > 0 for a
    subproblem solved again after rejected steps) and the ms of each step phase
    (``linearize_ms, canonicalize_ms, solve_ms, other_ms``); NaN is written as None."""
    rows = []
    for rec, label in zip(history, phases(history, delta_min)):
        row = dict(iteration=int(rec.iteration), phase=label, delta=_num(rec.delta),
                   rule=rec.rule, J_px=_num(rec.J_px), J_ep=_num(rec.J_ep),
                   cost=_num(rec.cost), violation=_num(rec.violation),
                   worst_row=rec.worst_row, retry=int(rec.retry))
        for p in STEP_PHASES:
            row[f'{p}_ms'] = _num(rec.phase_ms.get(p, 0.0))
        rows.append(row)
    return rows


def boundaries(labels):
    """``[(index, phase)]`` where a new phase starts in ``labels`` (the first included)."""
    return [(k, lab) for k, lab in enumerate(labels) if k == 0 or lab != labels[k - 1]]
