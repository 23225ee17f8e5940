"""Settings of the CI-SCvx solver: one table, and the frozen dataclasses made from it.

:data:`SOLVER_SETTINGS` is the only place where a setting's type, default, range, section and
meaning are written. From it come

* :class:`SolverSettings`, every setting of one solve (task files' ``solver:`` section, the CLI's
  ``--set NAME=VALUE``, ``GoalState.solver_overrides``; all use the flat names of the table);
* :class:`ScpSettings`, the ``scp`` section, which the SCP loop (Algorithm 1) reads;
* the planner's ROS parameters ``solver.<name>`` (``ciscvx_ros/params.py``), one per setting of
  :data:`EXPORTED_SETTINGS` (every section but ``experimental``).

Values given as text (``--set``, goal overrides) are read by :func:`parse_value`, by the table's
type and without YAML; every other value goes through :func:`coerce`.
"""
import dataclasses
import math
import numbers
from dataclasses import dataclass

from .limits import short_repr

SECTIONS = ('transcription', 'scp', 'refine', 'clarabel', 'verify', 'experimental')
EXPERIMENTAL = 'experimental'


@dataclass(frozen=True)
class Setting:
    """One solver setting.

    Attributes:
        name: flat, unique name (``solver: {nodes: 15}``, ``--set nodes=11``, ``solver.nodes``).
        type: ``int``, ``float`` or ``bool``.
        default: the value when nothing sets it (of ``type``).
        range: inclusive ``(lo, hi)`` of an int or float; None for a bool.
        section: one of :data:`SECTIONS`; ``experimental`` settings are accepted everywhere but
            not declared as ROS parameters.
        description: what it does (also the ROS parameter's description).
    """

    name: str
    type: type
    default: object
    range: tuple
    section: str
    description: str

    def __post_init__(self):
        if self.type not in (int, float, bool):
            raise TypeError(f'setting {self.name}: type must be int, float or bool')
        if (self.range is None) != (self.type is bool):
            raise TypeError(f'setting {self.name}: a range for numbers, none for bools')
        if self.section not in SECTIONS:
            raise ValueError(f'setting {self.name}: unknown section {self.section!r}')
        if type(self.default) is not self.type or _checked(self, self.default) != self.default:
            raise ValueError(f'setting {self.name}: default {self.default!r} is not a valid '
                             f'{self.type.__name__}')

    @property
    def lo(self):
        return None if self.range is None else self.range[0]

    @property
    def hi(self):
        return None if self.range is None else self.range[1]

    @property
    def exported(self) -> bool:
        """Declared as the ROS parameter ``solver.<name>`` (every section but experimental)."""
        return self.section != EXPERIMENTAL

    @property
    def range_text(self) -> str:
        """``'[lo, hi]'``, or ``''`` for a bool."""
        return '' if self.range is None else f'[{_num(self.lo)}, {_num(self.hi)}]'


# ------------------------------------------------------------------------------------------------
# Values: the one parser and the one check
# ------------------------------------------------------------------------------------------------
_UNKNOWN_SHOWN = 5    # unknown names named in the message and searched for close matches


def _num(v):
    return str(v) if isinstance(v, int) else f'{v:.10g}'


def _show(value):
    """``repr(value)`` cut to 40 characters, for any value (``limits.short_repr``: a nested
    list or an int of 4300+ digits has no plain repr)."""
    return short_repr(value, 40)


def _spec(name):
    spec = SOLVER_SETTINGS.get(name) if isinstance(name, str) else None
    if spec is None:
        raise ValueError(unknown_message([name]))
    return spec


def unknown_message(names):
    """The error text for unknown setting ``names``: the first few, with close matches (one
    ``difflib`` search over at most :data:`_UNKNOWN_SHOWN` names, each cut to 40 characters, so
    a mapping of any size is rejected in constant time)."""
    import difflib
    names = list(names)
    shown = [n[:40] if isinstance(n, str) else _show(n) for n in names[:_UNKNOWN_SHOWN]]
    hints = sorted({m for u in shown for m in difflib.get_close_matches(u, SOLVER_SETTINGS, n=3)})
    hint = f'; did you mean {", ".join(hints)}?' if hints else ''
    more = f' and {len(names) - len(shown)} more' if len(names) > len(shown) else ''
    return (f'unknown solver setting(s) {", ".join(shown)}{more}{hint} ({len(SOLVER_SETTINGS)} '
            'settings exist: see SOLVER_SETTINGS in ciscvx_core/config.py)')


def parse_value(name, text):
    """The value of setting ``name`` read from ``text`` by the table's type (no YAML).

    bool: ``true``/``false``/``1``/``0``, case-insensitive; int: an integer (``'1e3'`` too, not
    ``'1.5'``); float: a finite number (``'1e-4'``). Surrounding blanks are ignored. Raises
    ValueError naming the setting, the text and, when out of range, the range.
    """
    spec = _spec(name)
    s = str(text).strip()
    if spec.type is bool:
        word = s.lower()
        if word in ('true', '1'):
            return True
        if word in ('false', '0'):
            return False
        raise ValueError(f'solver setting {name} must be true or false (or 1 or 0), got '
                         f'{_show(text)}')
    try:
        value = int(s) if spec.type is int else float(s)
    except ValueError:
        try:   # an int setting given as '1e3' or '5.0'; 4300+ digits: inf, rejected below
            value = float(s)
        except ValueError:
            raise ValueError(f'solver setting {name} must be '
                             f'{"an integer" if spec.type is int else "a number"}, got '
                             f'{_show(text)}') from None
    return _checked(spec, value)


def coerce(name, value):
    """``value`` as the type of setting ``name``, checked against its range; text goes through
    :func:`parse_value`. Raises ValueError (unknown name, wrong type, non-finite, out of
    range)."""
    if isinstance(value, str):
        return parse_value(name, value)
    return _checked(_spec(name), value)


def _checked(spec, value, range_=None):
    """A non-text ``value`` as ``spec.type`` within ``range_`` (default ``spec.range``), else
    ValueError."""
    name = spec.name
    lo, hi = range_ or spec.range or (None, None)
    if spec.type is bool:
        if isinstance(value, numbers.Integral) and value in (0, 1):   # True, False, 1, 0
            return bool(value)
        raise ValueError(f'solver setting {name} must be a bool (true/false, or 1/0), got '
                         f'{_show(value)}')
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f'solver setting {name} must be a number, got {_show(value)}')
    if spec.type is int and isinstance(value, numbers.Integral):
        value = int(value)
    else:
        try:
            value = float(value)
        except OverflowError:
            raise ValueError(f'solver setting {name} = {_show(value)} is outside '
                             f'[{_num(lo)}, {_num(hi)}]') from None
        if not math.isfinite(value):
            raise ValueError(f'solver setting {name} must be finite, got {value!r}')
        if spec.type is int:
            if not value.is_integer():
                raise ValueError(f'solver setting {name} must be an integer, got {value!r}')
            value = int(value)
    if not lo <= value <= hi:
        raise ValueError(f'solver setting {name} = {_show(value)} is outside '
                         f'[{_num(lo)}, {_num(hi)}]')
    return value


# ------------------------------------------------------------------------------------------------
# The table
# ------------------------------------------------------------------------------------------------
def _section(section, *rows):
    return tuple(Setting(name, type_, default, range_, section, description)
                 for name, type_, default, range_, description in rows)


_EXPERIMENTAL_NOTE = 'Experimental (no task or test sets it; not a ROS parameter): '

_TABLE = (
    # transcription of problem (17) (paper Sec. IV; values from Sec. VI)
    _section(
        'transcription',
        ('nodes', int, 15, (3, 200), 'grid nodes N'),
        ('substeps', int, 10, (1, 100), 'Runge-Kutta substeps per interval'),
        ('integrator_order', int, 5, (4, 5), "fixed-step Runge-Kutta scheme of the "
         "transcription: 4 classical RK4, 5 the fifth-order weights of Fehlberg's RK4(5) pair"),
        ('rk_stage_loop_links', int, 2, (0, 1000), "the linearization's interval "
         'sensitivities run their RK stages in a loop whose body evaluates the dynamics once, '
         'as every other integration does, on a robot of at most this many links, and '
         'unrolled on a larger one (0: unrolled on every robot). Looped: the same arithmetic '
         'from a graph about the stage count smaller, so a shorter first compile; measured per '
         'call as fast on the 2-link monopod, slower on the 5-link biped'),
        ('seed', int, 0, (0, 2 ** 31 - 1), 'seed of the initial guess (contact forces sampled '
         'from the friction cone)'),
        ('guess_start_load', bool, False, None, "naive guess: the contacts on the ground at "
         'the start carry the weight over the first interval (normal force m g shared, no '
         'tangential force) and the first node has no impulse, instead of the sampled ones '
         '(false: Sec. VI\'s samples everywhere)'),
        ('guess_start_static', bool, False, None, 'naive guess: the first interval holds '
         'the start pose at rest, its joint torques and the forces of the contacts on the '
         'ground those of static balance (least-squares accelerations at v = 0, in the '
         'friction cone) at both ends, and the first node has no impulse, instead of zero '
         "torques and the sampled forces (false: Sec. VI's guess)"),
        ('restart_start_stall', int, 50, (0, 100000), 'restart from the static, '
         'impulse-free start (guess_start_static and start_no_impulse) when, in the last this '
         'many iterations of the first run of Algorithm 1, at least 60 % ended with J_ep above '
         '100 eps_ep and the worst row on the first interval\'s dynamics: the relaxation '
         'launched the robot from its fixed start and that interval cannot be met from there; '
         'the restart gets what is left of max_iterations (0: off, the literal rule)'),
        ('start_no_impulse', bool, False, None, 'a start at rest (initial qvel zero) has '
         'no impact: the first node\'s impulses and impulse multipliers are fixed at zero '
         '(the unique solution of the impact conditions (6) at v- = 0), so the relaxation '
         'cannot launch the robot from the fixed start (false: they are free, the literal '
         'rule)'),
        ('friction', float, 1.0, (0.0, 10.0), 'friction coefficient mu of every contact'),
        ('restitution', float, 0.0, (0.0, 1.0), 'coefficient of restitution of every contact '
         '(6c)'),
        ('smooth', float, 5e-2, (1e-9, 1.0), 'width of the smooth norm/abs of contact forces '
         'and impulses, times m g (resp. the impulse scale)'),
        ('smooth_velocity', float, 0.015, (1e-9, 1.0), 'width of the smooth abs of the velocity '
         'residuals (lambda, restitution), times the velocity scale'),
        ('ramp', float, 1e-3, (1e-9, 1.0), 'width of the Huber ramp of the path constraints'),
        ('swing_clearance', float, 0.0, (0.0, 0.2), 'minimum swing clearance h, m: a path '
         'constraint (13) sd_i >= h tanh((v_t,i / swing_speed)^2) on every contact, so a foot '
         'that moves along the terrain faster than about swing_speed is at least about h above '
         'it while a stuck foot may touch it; adds one path state and the same inequality at '
         'both ends of every interval, so touchdowns and lift-offs are slow along the terrain '
         '(0: off, the paper\'s problem)'),
        ('swing_speed', float, 0.3, (1e-3, 10.0), 'swing clearance: the tangential foot speed '
         'v-bar, m/s, at which 76 % of swing_clearance is required (98 % at 1.5 v-bar, 0.5 % '
         'at v-bar / 14)'),
        ('dilation_max', float, 1.0, (1.0, 1e3), 'upper bound of the dilation set S, times the '
         'nominal interval length'),
        ('complementarity_average', bool, True, None, 'true: the integral '
         'cross-complementarity (17c) compares interval averages (integrals in normalized '
         'time); false: integrals in time / T-bar'),
        ('complementarity_endpoints', int, 1, (0, 2), 'pointwise (8) at both ends of each '
         'interval: 0 none, 1 the (phi_n, lambda) pair, 2 all three pairs'),
        ('w_torque', float, 1.0, (0.0, 1e6), 'weight of the cumulative squared joint torques'),
    ),
    # SCP loop and delta-homotopy (paper Sec. V, Algorithm 1; values from Sec. VI)
    _section(
        'scp',
        ('w_px', float, 2000.0, (1e-9, 1e12), 'proximal weight on ||zhat - zbarhat||^2 (scaled '
         'variables); paper: 2000'),
        ('w_ep', float, 50000.0, (1e-9, 1e12), 'exact-penalty weight on the l1 slacks '
         '(row-scaled units); paper: 50000'),
        ('delta0', float, 1.0, (1e-12, 1e6), 'initial tightness delta_0 of the '
         'complementarity relaxation (16); paper: 1'),
        ('delta_min', float, 1e-3, (1e-12, 1e6), 'delta tolerance delta_min of Algorithm 1, '
         'smaller than delta0; paper: 1e-3'),
        ('n_stall', int, 10, (1, 10000), 'stall horizon N_stall of Algorithm 1; paper: 10'),
        ('alpha', float, 0.85, (1e-6, 1.0 - 1e-9), 'shrink factor alpha of Algorithm 1; '
         'paper: 0.85'),
        ('eps_px', float, 1e-6, (0.0, 1e6), 'tolerance on J_px = ||zhat_{j+1} - zhat_j||^2 (a '
         'squared step in scaled variables: 1e-6 is a step of norm 1e-3 of the variable scales)'),
        ('eps_ep', float, 1e-5, (0.0, 1e6), 'tolerance on J_ep, the sum of the l1 slacks '
         '(row-scaled units)'),
        ('max_iterations', int, 2000, (1, 1000000), 'SCP iteration limit (subproblem solves)'),
        ('time_limit_s', float, 0.0, (0.0, 1e6), 'wall-clock limit of one solve, Algorithm 1 '
         'and the mode-fixed refinement together, s (0 = none)'),
        ('homotopy_floor_px', float, 1e-8, (0.0, 1e6), 'numerical zero of J_px in the '
         'comparisons of Algorithm 1: values below compare equal, so interior-point noise does '
         'not trigger the bisection (0: the exact rule)'),
        ('homotopy_floor_ep', float, 1e-7, (0.0, 1e6), 'numerical zero of J_ep in the '
         'comparisons of Algorithm 1 (J_ep noise is ~1e-10..1e-9; 0: the exact rule)'),
        ('clamp_delta', bool, True, None, 'true: the shrink gives max(alpha delta, delta_min), '
         "so delta never goes below delta_min and the loop ends by line 2's J criteria; "
         'false: the exact rule of Algorithm 1'),
        ('prox_growth', float, 1.0, (1.0, 1e3), 'adaptive proximal weight (a trust-region '
         'ratio test): after a step taken at an unchanged delta whose merit decrease (cost + '
         'w_ep times the l1 violation of the nonlinear rows) is below prox_ratio_low of the '
         'decrease the linearization predicted while its J_ep met eps_ep (a cycle that J_ep '
         "hides), the next subproblems' w_px is multiplied by this, up to prox_max_factor "
         'w_px; above prox_ratio_high it is divided by it, down to '
         'w_px; the J_px of the convergence test is scaled by (weight / w_px)^2 (1: w_px '
         'fixed, the literal rule)'),
        ('prox_max_factor', float, 100.0, (1.0, 1e6), 'adaptive proximal weight: the largest '
         'weight, times w_px'),
        ('prox_min_factor', float, 1.0, (1e-6, 1.0), 'adaptive proximal weight: the smallest '
         'weight, times w_px (below 1 the steps may grow where the linearization holds)'),
        ('prox_ratio_low', float, 0.25, (-1e6, 1.0), 'adaptive proximal weight: actual / '
         'predicted merit decrease below which the weight grows'),
        ('prox_ratio_high', float, 0.75, (0.0, 1e6), 'adaptive proximal weight: actual / '
         'predicted merit decrease above which the weight shrinks back toward w_px'),
        ('penalty_stall', int, 0, (0, 1000000), 'exact-penalty update: when J_ep has stayed '
         'above eps_ep for this many iterations (since the start or the last raise) and '
         'fallen by less than half over them, the penalty weight of the next subproblems is '
         'multiplied by penalty_growth, at most twice (0: w_ep fixed, the literal rule)'),
        ('penalty_growth', float, 10.0, (1.0, 1e4), 'exact-penalty update: the factor'),
        ('nonfinite_retries', int, 3, (0, 1000), 'a step to an iterate whose linearization '
         'has non-finite values (the model evaluated out of its range) is rejected: the '
         'iterate goes back to the one before it and the subproblem there is solved again '
         'with the proximal weight times 10 (a shorter step), up to this many times in a row; '
         'then the run ends with numerical_error (0: it ends at the first, the literal rule)'),
        ('homotopy_backoff', int, 0, (0, 1000000), 'stall back-off of Algorithm 1: when '
         'J_ep has stayed above eps_ep for this many iterations (since the start or the last '
         'back-off) and fallen by less than half over them, delta_{j+1} is raised by '
         'homotopy_backoff_factor (at most delta0): the iterate sits where the linearized '
         'constraints cannot be met at this delta, and a looser relaxation lets it leave '
         '(0: off, the literal rule)'),
        ('homotopy_backoff_factor', float, 10.0, (1.0, 1e6), 'stall back-off: the factor '
         'delta is raised by'),
        ('homotopy_settle_px', float, 3e-2, (0.0, 1e6), 'J_px below this compares equal in '
         "Algorithm 1's bisect and hold tests, as below homotopy_floor_px: a step that small "
         'is the iterate following a smaller delta, not a stall (0: off, the literal rule)'),
    ),
    # mode-fixed refinement after Algorithm 1 (transcription/modes.py)
    _section(
        'refine',
        ('refine_modes', bool, True, None, 'true: after Algorithm 1 converges, fix the contact '
         'modes it found and re-solve with each complementarity on its side (mode-fixed '
         'refinement)'),
        ('refine_slip', float, 3e-3, (1e-9, 1.0), 'refinement: bound on |lambda| / V-bar at '
         'every RK point of an interval held in contact'),
        ('refine_lift', float, 3e-3, (1e-9, 1.0), 'refinement: bound on sd / L-bar at every RK '
         'point of an interval held in contact'),
        ('refine_penalty_stall', int, 30, (0, 1000000), 'refinement: penalty_stall of its '
         'run (0: w_ep fixed, the literal rule); with every pair fixed, rows that the '
         'relaxation let go must hold, and at w_ep the l1 penalty of a stalling refinement '
         'was not exact (J_ep settled near 1e-4 while the cost rose)'),
        ('refine_pair_share', float, 0.6, (0.0, 1.0), 'refinement: on an interval held in '
         'contact whose peak normal force phi_n (times m g) would let phi_n * refine_slip or '
         'phi_n * refine_lift exceed this share of tol_complementarity, tighten both bounds '
         'there so that it cannot (the pairs of eq. 8 as the verification measures them; 0: '
         'the bounds as set everywhere)'),
        ('refine_pair_passes', int, 2, (1, 10), 'refinement (with refine_pair_share > 0): '
         "when a converged refinement's plan misses tol_complementarity, refine again from it "
         'with the stance bounds read at its own loads, up to this many refinements in all'),
        ('refine_substeps', int, 0, (0, 1000), 'refinement: RK substeps per interval of the '
         "integration whose points carry the stance bounds (0: substeps; more holds them "
         "between the dynamics' substep points too)"),
        ('refine_min_load', float, 0.05, (0.0, 1e3), 'refinement: an interval whose average '
         'normal force is below this (times m g) is held in flight'),
        ('refine_max_iterations', int, 300, (1, 1000000), 'refinement: SCP iteration limit'),
        ('refine_eps_px', float, 0.0, (0.0, 1e6), 'refinement: tolerance on J_px (0: eps_px); '
         'its J_ep tolerance is eps_ep'),
        ('refine_prox_growth', float, 4.0, (1.0, 1e3), "refinement: the ratio test of "
         "prox_growth on its proximal weight, with this factor, down to refine_prox_min_factor "
         'w_px and shrinking above refine_prox_ratio_high (prox_ratio_low and '
         'prox_max_factor as in Algorithm 1; 1: w_px fixed, the literal rule)'),
        ('refine_prox_min_factor', float, 0.01, (1e-6, 1.0), 'refinement: the smallest '
         'proximal weight of its ratio test, times w_px'),
        ('refine_prox_ratio_high', float, 0.3, (0.0, 1e6), 'refinement: actual / predicted '
         'merit decrease above which its proximal weight shrinks'),
        ('refine_after_stable', int, 20, (0, 1000000), 'refinement: enter it before Algorithm '
         '1 converges, at the first iterate whose contact modes (read as the refinement holds '
         'them) are those of the last this-many iterates, with delta <= refine_switch_ratio '
         'delta_min and J_ep <= eps_ep; if the refinement then fails, Algorithm 1 goes on '
         '(0: only after Algorithm 1 converges, the literal rule)'),
        ('refine_switch_ratio', float, 5.0, (1.0, 1e6), 'refinement: the largest delta / '
         'delta_min at which refine_after_stable may enter it'),
        ('refine_early_attempts', int, 3, (1, 1000), 'refinement entered early '
         '(refine_after_stable): how many times; after a failed one Algorithm 1 goes on and, '
         'while attempts are left, enters again once other contact modes than those that '
         'failed have stood as long (1: once, then only after Algorithm 1 converges)'),
        ('refine_tail_ep', float, 100.0, (1.0, 1e6), 'refinement entered early '
         '(refine_after_stable): at delta_min the stop accepts J_ep up to this times eps_ep '
         '(above delta_min: eps_ep); in the delta_min tail J_ep may settle above eps_ep '
         "with the modes long settled, and the refinement's own test then judges the plan "
         '(1: eps_ep everywhere)'),
        ('refine_early_cost_rise', float, 1.0, (0.0, 1e6), 'refinement entered early '
         '(refine_after_stable): give it up, and let Algorithm 1 go on, at the first iterate '
         "whose cost exceeds Algorithm 1's at the stop by this fraction of it (0: never)"),
    ),
    # convex subproblem (Clarabel; canonical/clarabel_backend.py)
    _section(
        'clarabel',
        ('clarabel_tol', float, 1e-8, (1e-14, 1e-2), 'Clarabel feasibility and gap '
         'tolerances'),
        ('clarabel_max_iter', int, 200, (5, 10000), 'Clarabel iteration limit'),
    ),
    # continuous-time verification (transcription/trajectory.py)
    _section(
        'verify',
        ('verify_substeps', int, 100, (1, 10000), 'RK4 substeps per interval of the '
         'verification'),
        ('tol_defect', float, 1e-3, (0.0, 1e6), 'max shooting defect at nodes (scaled units)'),
        ('tol_joint_drift', float, 1e-3, (0.0, 1.0), 'max joint-constraint drift, m'),
        ('tol_penetration', float, 1e-3, (0.0, 1.0), 'max penetration below the terrain, m'),
        ('tol_complementarity', float, 1e-2, (0.0, 1e6), 'max normalized '
         'cross-complementarity product between nodes'),
        ('tol_friction_cone', float, 1e-6, (0.0, 1.0), 'max friction-cone violation, times '
         'm g'),
        ('tol_goal', float, 1e-3, (0.0, 1e6), 'max distance to the fixed goal coordinates'),
    ),
    # read by the transcription, but no task or test sets them: kept at the values the math
    # was tuned with, accepted in task files and overrides, not declared as ROS parameters
    _section(
        EXPERIMENTAL,
        ('eps_path', float, 1e-4, (0.0, 1.0), _EXPERIMENTAL_NOTE + 'relaxation epsilon of the '
         'continuous-time path constraints (13), normalized units'),
        ('dilation_min', float, 0.1, (1e-3, 1.0), _EXPERIMENTAL_NOTE + 'lower bound of the '
         'dilation set S, times the nominal interval length'),
        ('complementarity_weight_lambda', float, 1.0, (1e-3, 1e6), _EXPERIMENTAL_NOTE +
         'weight of the integral of |lambda|~ in its cross-complementarity pair (17c): the '
         'pair is bounded by delta/(2 w)'),
        ('complementarity_weight_switch', float, 0.0, (0.0, 1.0), _EXPERIMENTAL_NOTE +
         'delta_w > 0: the lambda weight switches on late in the homotopy, w(delta) = '
         'clip(delta_w/delta, 1, w); 0: constant w'),
        ('row_scale_complementarity', float, 1.0, (1e-6, 1e6), _EXPERIMENTAL_NOTE + 'row '
         'scale of the relaxed complementarity rows (17c, 17f) in the l1 penalty'),
        ('w_time', float, 0.0, (0.0, 1e6), _EXPERIMENTAL_NOTE + 'weight of the final time'),
    ),
)

# name -> Setting, in table order (sections in the order of SECTIONS)
SOLVER_SETTINGS = {s.name: s for rows in _TABLE for s in rows}
if len(SOLVER_SETTINGS) != sum(len(rows) for rows in _TABLE):
    raise ValueError('solver setting names must be unique')
# the settings declared as ROS parameters ``solver.<name>``
EXPORTED_SETTINGS = tuple(s for s in SOLVER_SETTINGS.values() if s.exported)
# the settings of the SCP loop (ScpSettings' fields, less its internal fixed_delta)
SCP_SETTINGS = tuple(s for s in SOLVER_SETTINGS.values() if s.section == 'scp')


def _check_deltas(delta0, delta_min):
    if not delta_min < delta0:
        raise ValueError(f'solver setting delta_min ({delta_min}) must be smaller than delta0 '
                         f'({delta0})')


# ------------------------------------------------------------------------------------------------
# The dataclasses made from the table
# ------------------------------------------------------------------------------------------------
def _fields_from(specs):
    """Class decorator: a frozen dataclass whose first fields are ``specs`` (type and default
    from the table), then the fields the class declares itself; its docstring gains the
    table's descriptions."""
    specs = tuple(specs)

    def wrap(cls):
        own = dict(cls.__dict__.get('__annotations__', {}))
        cls.__annotations__ = {**{s.name: s.type for s in specs}, **own}
        for s in specs:
            setattr(cls, s.name, s.default)
        lines = [f'    {s.name} ({s.type.__name__}, {s.section}, default {s.default!r}'
                 f'{", " + s.range_text if s.range else ""}): {s.description}' for s in specs]
        cls.__doc__ = (cls.__doc__ or '').rstrip() + '\n\nSettings (from SOLVER_SETTINGS):\n' + \
            '\n'.join(lines) + '\n'
        return dataclass(frozen=True)(cls)
    return wrap


@_fields_from(SCP_SETTINGS)
class ScpSettings:
    """The SCP loop's settings: prox-linear SCP with exact l1 penalty and backtracking
    delta-homotopy (Algorithm 1); the ``scp`` section of :data:`SOLVER_SETTINGS`.

    ``fixed_delta`` (internal, not a solver setting): no homotopy; every subproblem is solved at
    delta0 and the loop ends when J_px <= eps_px and J_ep <= eps_ep after at least one iteration
    (delta_min, n_stall and alpha are unused). The mode-fixed refinement after Algorithm 1 runs
    this way, at the delta Algorithm 1 ended at, which may lie below delta0's range: with
    ``fixed_delta`` delta0 only needs to be finite and > 0.
    """

    fixed_delta: bool = False

    def __post_init__(self):
        self.validate()

    def validate(self) -> 'ScpSettings':
        """Coerce and check every value against the table (ValueError naming the setting);
        returns self."""
        if self.fixed_delta not in (True, False):
            raise ValueError(f'ScpSettings.fixed_delta must be a bool, got '
                             f'{_show(self.fixed_delta)}')
        object.__setattr__(self, 'fixed_delta', bool(self.fixed_delta))
        for spec in SCP_SETTINGS:
            value = getattr(self, spec.name)
            if spec.name == 'delta0' and self.fixed_delta:
                value = _checked(spec, value, (0.0, spec.hi))
                if not value > 0:
                    raise ValueError(f'ScpSettings.delta0 must be > 0, got {value}')
            else:
                value = coerce(spec.name, value)
            object.__setattr__(self, spec.name, value)
        if not self.fixed_delta:
            _check_deltas(self.delta0, self.delta_min)
        return self

    def replace(self, **overrides) -> 'ScpSettings':
        """A validated copy with ``overrides`` (unknown names raise TypeError)."""
        return dataclasses.replace(self, **overrides)


@_fields_from(SOLVER_SETTINGS.values())
class SolverSettings:
    """Every setting of one CI-SCvx solve, with the paper's defaults (Sec. VI).

    Construction, ``SolverSettings.from_dict({...})`` and :meth:`replace` coerce each value by
    the table (:func:`coerce`: text is parsed, 0/1 read as bools) and check its range;
    ``delta_min`` must be smaller than ``delta0``. Unknown names are rejected with a readable
    message.
    """

    def __post_init__(self):
        for name in SOLVER_SETTINGS:
            object.__setattr__(self, name, coerce(name, getattr(self, name)))
        _check_deltas(self.delta0, self.delta_min)

    @classmethod
    def from_dict(cls, values=None, base=None):
        """Settings from a mapping ``{name: value}`` of overrides (values typed or text) on
        top of ``base`` or the defaults."""
        values = dict(values or {})
        unknown = [k for k in values if not isinstance(k, str) or k not in SOLVER_SETTINGS]
        if unknown:
            raise ValueError(unknown_message(unknown))
        return dataclasses.replace(base or cls(), **values)

    def replace(self, **overrides):
        return SolverSettings.from_dict(overrides, base=self)

    def scp(self) -> ScpSettings:
        """The SCP-loop part as :class:`ScpSettings`."""
        return ScpSettings(**{s.name: getattr(self, s.name) for s in SCP_SETTINGS})

    def as_dict(self):
        return dataclasses.asdict(self)
