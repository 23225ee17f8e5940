"""Settings of the CI-SCvx solver core (frozen, validated dataclasses).

Each settings class is a self-contained section; ``replace(**overrides)`` returns a validated copy.
"""
import dataclasses
import math
import numbers
from dataclasses import dataclass


# ------------------------------------------------------------------------------------------------
# SCP loop and delta-homotopy (paper Sec. V, Algorithm 1; values from Sec. VI)
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ScpSettings:
    """Prox-linear SCP with exact l1 penalty and backtracking delta-homotopy (Algorithm 1).

    Attributes:
        w_px: proximal weight on ``||zhat - zbarhat||^2`` (scaled variables); paper: 2000.
        w_ep: exact-penalty weight on the l1 slacks (row-scaled units); paper: 50000.
        delta0: initial tightness of the complementarity relaxation (16); paper: 1.
        delta_min: delta tolerance, ``< delta0``; paper: 1e-3.
        n_stall: stall horizon N_stall of Algorithm 1; paper: 10.
        alpha: shrink factor in (0, 1); paper: 0.85.
        eps_px: tolerance on J_px = ||zhat_{j+1} - zhat_j||^2 (a squared step in scaled
            variables, so 1e-6 means a step of norm 1e-3 of the variable scales; the paper gives
            no value).
        eps_ep: tolerance on J_ep (sum of l1 slacks, row-scaled units); 1e-5.
        max_iterations: limit on subproblem solves.
        time_limit_s: wall-clock limit of the loop in seconds, 0 = none.
        homotopy_floor_px, homotopy_floor_ep: numerical zero of J_px / J_ep in Algorithm 1's
            comparisons ("has not decreased" is read on ``max(J, floor)``): values below the floor
            compare equal, so interior-point noise (J_ep ~1e-10..1e-9) does not trigger the
            bisection; 1e-2 eps_px and 1e-2 eps_ep. 0 gives the exact rule.
        clamp_delta: the shrink gives ``max(alpha delta, delta_min)``, so delta never goes below
            delta_min and the loop ends by line 2's J criteria (False: the exact rule, delta keeps
            shrinking while J_px > eps_px).
        fixed_delta: no homotopy: every subproblem is solved at delta0 and the loop ends when
            J_px <= eps_px and J_ep <= eps_ep after at least one iteration (delta_min, n_stall
            and alpha are unused). The mode-fixed refinement after Algorithm 1 runs this way.
    """

    w_px: float = 2000.0
    w_ep: float = 50000.0
    delta0: float = 1.0
    delta_min: float = 1e-3
    n_stall: int = 10
    alpha: float = 0.85
    eps_px: float = 1e-6
    eps_ep: float = 1e-5
    max_iterations: int = 2000
    time_limit_s: float = 0.0
    homotopy_floor_px: float = 1e-8
    homotopy_floor_ep: float = 1e-7
    clamp_delta: bool = True
    fixed_delta: bool = False

    def __post_init__(self):
        self.validate()

    def validate(self) -> 'ScpSettings':
        """Raise ValueError with a readable message when a value is out of range."""
        def finite(name):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
                raise ValueError(f'ScpSettings.{name} must be a finite number, got {v!r}')
            return v

        def integer(name, lo):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < lo:
                raise ValueError(f'ScpSettings.{name} must be an int >= {lo}, got {v!r}')

        if finite('w_px') <= 0:
            raise ValueError(f'ScpSettings.w_px must be > 0, got {self.w_px}')
        if finite('w_ep') <= 0:
            raise ValueError(f'ScpSettings.w_ep must be > 0, got {self.w_ep}')
        if finite('delta0') <= 0:
            raise ValueError(f'ScpSettings.delta0 must be > 0, got {self.delta0}')
        if not 0 < finite('delta_min') < self.delta0 and not self.fixed_delta:
            raise ValueError('ScpSettings.delta_min must satisfy 0 < delta_min < delta0, got '
                             f'delta_min={self.delta_min}, delta0={self.delta0}')
        integer('n_stall', 1)
        if not 0 < finite('alpha') < 1:
            raise ValueError(f'ScpSettings.alpha must be in (0, 1), got {self.alpha}')
        if finite('eps_px') < 0:
            raise ValueError(f'ScpSettings.eps_px must be >= 0, got {self.eps_px}')
        if finite('eps_ep') < 0:
            raise ValueError(f'ScpSettings.eps_ep must be >= 0, got {self.eps_ep}')
        integer('max_iterations', 1)
        if finite('time_limit_s') < 0:
            raise ValueError('ScpSettings.time_limit_s must be >= 0 (0 = none), got '
                             f'{self.time_limit_s}')
        for name in ('homotopy_floor_px', 'homotopy_floor_ep'):
            if finite(name) < 0:
                raise ValueError(f'ScpSettings.{name} must be >= 0, got {getattr(self, name)}')
        if self.clamp_delta not in (True, False, 0, 1):
            raise ValueError(f'ScpSettings.clamp_delta must be a bool, got {self.clamp_delta!r}')
        if self.fixed_delta not in (True, False, 0, 1):
            raise ValueError(f'ScpSettings.fixed_delta must be a bool, got {self.fixed_delta!r}')
        return self

    def replace(self, **overrides) -> 'ScpSettings':
        """A validated copy with ``overrides`` (unknown names raise TypeError)."""
        return dataclasses.replace(self, **overrides)


# ------------------------------------------------------------------------------------------------
# All solver settings of a solve, flat (task files' `solver:` section, GoalState overrides and the
# planner's ROS parameters all use these names)
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Setting:
    """Type, allowed range and meaning of one solver setting (drives validation and the ROS
    parameter declarations)."""

    type: type
    lo: float
    hi: float
    description: str


_SCP_FIELDS = tuple(f.name for f in dataclasses.fields(ScpSettings) if f.name != 'fixed_delta')

SOLVER_SETTINGS = {
    # transcription of problem (17)
    'nodes': Setting(int, 3, 200, 'grid nodes N'),
    'substeps': Setting(int, 1, 100, 'Runge-Kutta substeps per interval'),
    'integrator_order': Setting(int, 4, 5, 'fixed-step Runge-Kutta scheme of the transcription: '
                                '4 classical RK4, 5 the fifth-order weights of Fehlberg\'s '
                                'RK4(5) pair'),
    'seed': Setting(int, 0, 2 ** 31 - 1, 'seed of the initial guess (contact forces sampled '
                    'from the friction cone)'),
    'friction': Setting(float, 0.0, 10.0, 'friction coefficient mu of every contact'),
    'restitution': Setting(float, 0.0, 1.0, 'coefficient of restitution of every contact (6c)'),
    'eps_path': Setting(float, 0.0, 1.0, 'relaxation epsilon of the continuous-time path '
                        'constraints (13), normalized units'),
    'smooth': Setting(float, 1e-9, 1.0, 'width of the smooth norm/abs of contact forces and '
                      'impulses, times m g (resp. the impulse scale)'),
    'smooth_velocity': Setting(float, 1e-9, 1.0, 'width of the smooth abs of the velocity '
                               'residuals (lambda, restitution), times the velocity scale'),
    'ramp': Setting(float, 1e-9, 1.0, 'width of the Huber ramp of the path constraints'),
    'dilation_min': Setting(float, 1e-3, 1.0, 'lower bound of the dilation set S, times the '
                            'nominal interval length'),
    'dilation_max': Setting(float, 1.0, 1e3, 'upper bound of the dilation set S, times the '
                            'nominal interval length'),
    'complementarity_average': Setting(int, 0, 1, '1: the integral cross-complementarity '
                                       '(17c) compares interval averages (integrals in '
                                       'normalized time), 0: integrals in time / T-bar'),
    'complementarity_weight_lambda': Setting(float, 1e-3, 1e6, 'weight of the integral of '
                                             '|lambda|~ in its cross-complementarity pair '
                                             '(17c): the pair is bounded by delta/(2 w)'),
    'complementarity_weight_switch': Setting(float, 0.0, 1.0, 'delta_w > 0: the lambda weight '
                                             'switches on late in the homotopy, w(delta) = '
                                             'clip(delta_w/delta, 1, w); 0: constant w'),
    'complementarity_endpoints': Setting(int, 0, 2, 'pointwise (8) at both ends of each '
                                         'interval: 0 none, 1 the (phi_n, lambda) pair, 2 all '
                                         'three pairs'),
    'row_scale_complementarity': Setting(float, 1e-6, 1e6, 'row scale of the relaxed '
                                         'complementarity rows (17c, 17f) in the l1 penalty'),
    'refine_modes': Setting(int, 0, 1, '1: after Algorithm 1 converges, fix the contact modes '
                            'it found and re-solve with each complementarity on its side '
                            '(mode-fixed refinement)'),
    'refine_slip': Setting(float, 1e-9, 1.0, 'refinement: bound on |lambda| / V-bar at every RK '
                           'point of an interval held in contact'),
    'refine_lift': Setting(float, 1e-9, 1.0, 'refinement: bound on sd / L-bar at every RK point '
                           'of an interval held in contact'),
    'refine_substeps': Setting(int, 0, 1000, 'refinement: RK substeps per interval of the '
                               'integration whose points carry the stance bounds (0: substeps; '
                               'more holds them between the dynamics\' substep points too)'),
    'refine_min_load': Setting(float, 0.0, 1e3, 'refinement: an interval whose average normal '
                               'force is below this (times m g) is held in flight'),
    'refine_max_iterations': Setting(int, 1, 1000000, 'refinement: SCP iteration limit'),
    'refine_eps_px': Setting(float, 0.0, 1e6, 'refinement: tolerance on J_px (0: eps_px); its '
                             'J_ep tolerance is eps_ep'),
    'w_torque': Setting(float, 0.0, 1e6, 'weight of the cumulative squared joint torques'),
    'w_time': Setting(float, 0.0, 1e6, 'weight of the final time'),
    # SCP and Algorithm 1
    'w_px': Setting(float, 1e-9, 1e12, 'proximal weight'),
    'w_ep': Setting(float, 1e-9, 1e12, 'exact-penalty weight'),
    'delta0': Setting(float, 1e-12, 1e6, 'initial relaxation delta_0 of (16)'),
    'delta_min': Setting(float, 1e-12, 1e6, 'termination tolerance delta_min (< delta0)'),
    'n_stall': Setting(int, 1, 10000, 'stall horizon N_stall of Algorithm 1'),
    'alpha': Setting(float, 1e-6, 1.0 - 1e-9, 'shrink factor alpha of Algorithm 1'),
    'eps_px': Setting(float, 0.0, 1e6, 'tolerance on the proximal term J_px'),
    'eps_ep': Setting(float, 0.0, 1e6, 'tolerance on the exact-penalty term J_ep'),
    'max_iterations': Setting(int, 1, 1000000, 'SCP iteration limit'),
    'time_limit_s': Setting(float, 0.0, 1e6, 'wall-clock limit of one solve, s (0 = none)'),
    'homotopy_floor_px': Setting(float, 0.0, 1e6, 'numerical zero of J_px in the comparisons of '
                                 'Algorithm 1 (values below compare equal)'),
    'homotopy_floor_ep': Setting(float, 0.0, 1e6, 'numerical zero of J_ep in the comparisons of '
                                 'Algorithm 1 (values below compare equal)'),
    'clamp_delta': Setting(int, 0, 1, '1: delta never shrinks below delta_min (0: the exact '
                           'rule of Algorithm 1)'),
    # convex subproblem (Clarabel)
    'clarabel_tol': Setting(float, 1e-14, 1e-2, 'Clarabel feasibility and gap tolerances'),
    'clarabel_max_iter': Setting(int, 5, 10000, 'Clarabel iteration limit'),
    # continuous-time verification
    'verify_substeps': Setting(int, 1, 10000, 'RK4 substeps per interval of the verification'),
    'tol_defect': Setting(float, 0.0, 1e6, 'max shooting defect at nodes (scaled units)'),
    'tol_joint_drift': Setting(float, 0.0, 1.0, 'max joint-constraint drift, m'),
    'tol_penetration': Setting(float, 0.0, 1.0, 'max penetration below the terrain, m'),
    'tol_complementarity': Setting(float, 0.0, 1e6, 'max normalized cross-complementarity '
                                   'product between nodes'),
    'tol_friction_cone': Setting(float, 0.0, 1.0, 'max friction-cone violation, times m g'),
    'tol_goal': Setting(float, 0.0, 1e6, 'max distance to the fixed goal coordinates'),
}


@dataclass(frozen=True)
class SolverSettings:
    """Every setting of one CI-SCvx solve, with the paper's defaults (Sec. VI).

    ``SolverSettings.from_dict({...})`` and :meth:`replace` validate types and ranges against
    :data:`SOLVER_SETTINGS` and reject unknown names with a readable message.
    """

    nodes: int = 15
    substeps: int = 10
    integrator_order: int = 5
    seed: int = 0
    friction: float = 1.0
    restitution: float = 0.0
    eps_path: float = 1e-4
    smooth: float = 5e-2
    smooth_velocity: float = 0.015
    ramp: float = 1e-3
    dilation_min: float = 0.1
    dilation_max: float = 1.0
    complementarity_average: int = 1
    complementarity_weight_lambda: float = 1.0
    complementarity_weight_switch: float = 0.0
    complementarity_endpoints: int = 1
    row_scale_complementarity: float = 1.0
    refine_modes: int = 1
    refine_slip: float = 3e-3
    refine_lift: float = 3e-3
    refine_substeps: int = 0
    refine_min_load: float = 0.05
    refine_max_iterations: int = 300
    refine_eps_px: float = 0.0
    w_torque: float = 1.0
    w_time: float = 0.0
    w_px: float = ScpSettings.w_px
    w_ep: float = ScpSettings.w_ep
    delta0: float = ScpSettings.delta0
    delta_min: float = ScpSettings.delta_min
    n_stall: int = ScpSettings.n_stall
    alpha: float = ScpSettings.alpha
    eps_px: float = ScpSettings.eps_px
    eps_ep: float = ScpSettings.eps_ep
    max_iterations: int = ScpSettings.max_iterations
    time_limit_s: float = ScpSettings.time_limit_s
    homotopy_floor_px: float = ScpSettings.homotopy_floor_px
    homotopy_floor_ep: float = ScpSettings.homotopy_floor_ep
    clamp_delta: int = int(ScpSettings.clamp_delta)
    clarabel_tol: float = 1e-8
    clarabel_max_iter: int = 200
    verify_substeps: int = 100
    tol_defect: float = 1e-3
    tol_joint_drift: float = 1e-3
    tol_penetration: float = 1e-3
    tol_complementarity: float = 1e-2
    tol_friction_cone: float = 1e-6
    tol_goal: float = 1e-3

    def __post_init__(self):
        for name, spec in SOLVER_SETTINGS.items():
            object.__setattr__(self, name, _coerce(name, getattr(self, name), spec))
        if not self.delta_min < self.delta0:
            raise ValueError(f'solver setting delta_min ({self.delta_min}) must be smaller than '
                             f'delta0 ({self.delta0})')
        self.scp()  # ScpSettings' own validation

    @classmethod
    def from_dict(cls, values=None, base=None):
        """Settings from a mapping of overrides (on top of ``base`` or the defaults)."""
        values = dict(values or {})
        unknown = sorted(set(values) - set(SOLVER_SETTINGS), key=str)
        if unknown:
            import difflib
            hints = sorted({m for u in unknown
                            for m in difflib.get_close_matches(str(u), SOLVER_SETTINGS, n=3)})
            hint = f'; did you mean {", ".join(hints)}?' if hints else ''
            names = ', '.join(str(u)[:40] for u in unknown[:5])
            raise ValueError(f'unknown solver setting(s) {names}{hint} ({len(SOLVER_SETTINGS)} '
                             'settings exist: see SOLVER_SETTINGS in ciscvx_core/config.py)')
        return dataclasses.replace(base or cls(), **values)

    def replace(self, **overrides):
        return SolverSettings.from_dict(overrides, base=self)

    def scp(self) -> ScpSettings:
        """The SCP-loop part as :class:`ScpSettings`."""
        values = {name: getattr(self, name) for name in _SCP_FIELDS}
        values['clamp_delta'] = bool(values['clamp_delta'])
        return ScpSettings(**values)

    def as_dict(self):
        return dataclasses.asdict(self)


def _coerce(name, value, spec):
    """``value`` as ``spec.type`` within ``[spec.lo, spec.hi]``, else ValueError."""
    if isinstance(value, str):
        import yaml
        try:
            value = yaml.safe_load(value)
        except yaml.YAMLError:
            raise ValueError(f'solver setting {name}: cannot parse {value!r}') from None
        if isinstance(value, str):   # YAML 1.1 reads '1e-4' (no dot) as a string
            try:
                value = float(value)
            except ValueError:
                raise ValueError(f'solver setting {name} must be a number, got '
                                 f'{value!r}') from None
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f'solver setting {name} must be a number, got {value!r}')
    if spec.type is not int and not isinstance(value, float):
        try:
            value = float(value)
        except OverflowError:
            raise ValueError(f'solver setting {name} = {value!r:.40} is out of range') from None
    if spec.type is int:
        if isinstance(value, float) and not value.is_integer():
            raise ValueError(f'solver setting {name} must be an integer, got {value!r}')
        value = int(value)
    else:
        value = float(value)
    if not (math.isfinite(value) and spec.lo <= value <= spec.hi):
        raise ValueError(f'solver setting {name} = {value!r} is outside [{spec.lo}, {spec.hi}]')
    return value
