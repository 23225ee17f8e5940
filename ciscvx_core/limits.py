"""The documented limits of a goal or task: how much work it may ask of validation, and the
physical range of every quantity it gives. One place; ``docs/reliability.md`` lists them.

Validation (``transcription.task.make_task``, ``io.tasks.task_from_dict``,
``ciscvx_ros.convert.task_from_goal``) checks the size limits first, before anything is parsed or
converted, so an oversized goal costs next to nothing; then the physical bounds, so that no value
that passes can make the solve's data non-finite (a root at 1e308 m, a horizon of 1e308 s).

Sizes (a goal message or task mapping):

* at most :data:`MAX_SOLVER_OVERRIDES` solver overrides (more than the settings that exist, see
  ``config.SOLVER_SETTINGS``); override keys of at most :data:`MAX_OVERRIDE_KEY_LENGTH`
  characters (the longest name has 29) and text values of at most
  :data:`MAX_OVERRIDE_VALUE_LENGTH` (any number in any notation fits):
  ``INVALID_SOLVER_OVERRIDE``;
* ``request_id`` and a task's ``name`` at most :data:`MAX_ID_LENGTH` characters
  (``INVALID_TASK``); robot names and terrain types at most :data:`MAX_WORD_LENGTH`
  (``UNKNOWN_ROBOT``, ``UNKNOWN_TERRAIN``: no longer word names one);
* a state vector longer than the robot's ``nq`` / ``nv`` is ``INVALID_STATE`` before any entry
  is read.

Physical bounds, from the robots' scale. The shipped robots (``transcription.scales``) have a
length scale L̄ of 0.14-0.28 m, a velocity scale V̄ = sqrt(g L̄) of 1.2-1.7 m/s (V̄ / L̄ = 6-8
rad/s) and stand 0.6-1.0 m tall; their shipped tasks move at most 3.2 m in at most 3.2 s. Each
bound below is one to two orders of magnitude beyond that (so no plausible goal meets it) and far
below where a float or the solver's scaling breaks down. Two limits tie the task to the solver
settings (``transcription.task.check_discretization``): the initial guess's Runge-Kutta substep
and the rotation of the fastest initial joint velocity over it, beyond which the explicit
integration of the initial guess diverges.
"""
import math
import reprlib

# ------------------------------------------------------------------------------------------------
# sizes
# ------------------------------------------------------------------------------------------------
#: Solver overrides per goal or task (``INVALID_SOLVER_OVERRIDE``): room for every setting once.
MAX_SOLVER_OVERRIDES = 128
#: Characters of an override key (``INVALID_SOLVER_OVERRIDE``); the longest name has 29.
MAX_OVERRIDE_KEY_LENGTH = 64
#: Characters of an override's text value (``INVALID_SOLVER_OVERRIDE``).
MAX_OVERRIDE_VALUE_LENGTH = 256
#: Characters of a goal's ``request_id`` or a task's ``name`` (``INVALID_TASK``).
MAX_ID_LENGTH = 256
#: Characters of a robot name (``UNKNOWN_ROBOT``) or a terrain type (``UNKNOWN_TERRAIN``).
MAX_WORD_LENGTH = 64

# ------------------------------------------------------------------------------------------------
# physical bounds (INVALID_STATE unless said otherwise)
# ------------------------------------------------------------------------------------------------
#: m; |root x| of an initial or goal position (350-700 L̄; the MJCF floors span +-40 m).
MAX_ROOT_X = 100.0
#: m; height of the root body above z = 0 (the root body's MJCF ``pos`` z plus ``rootz``), at
#: most this: 10-16 times the robots' standing height.
MAX_ROOT_HEIGHT = 10.0
#: m; the root body lies at most this far below the terrain's lowest point, and no contact
#: point of the initial state deeper than this below the terrain (the first node would be
#: infeasible).
MAX_START_PENETRATION = 1e-3
#: rad; |angle| of the root pitch and of every hinge without a joint range: two turns (a start
#: after one flip, a goal one more flip away). Limited hinges are held to their MJCF range
#: (``GOAL_OUTSIDE_LIMITS``).
MAX_HINGE_ANGLE = 4.0 * math.pi
#: m/s; |velocity| of the root slides (60-85 V̄).
MAX_LINEAR_VELOCITY = 100.0
#: rad/s; |angular velocity| of the root pitch and the hinges (12-17 V̄ / L̄).
MAX_ANGULAR_VELOCITY = 100.0
#: s; the smallest final-time bound, ``min_final_time`` (``INVALID_HORIZON``): five 2 ms MuJoCo
#: steps of the monopod and biped; shorter is no motion, and a subnormal horizon overflows the
#: interval scale 1 / T̄.
MIN_FINAL_TIME = 0.01
#: s; the largest final-time bound, ``max_final_time`` (``INVALID_HORIZON``); the shipped tasks
#: plan at most 3.2 s.
MAX_FINAL_TIME = 60.0
#: s; the Runge-Kutta substep of the initial guess, ``T̄ / substeps`` with the nominal interval
#: ``T̄ = (t_min + t_max) / (2 (nodes - 1))`` (``INVALID_HORIZON``). The guess integrates every
#: interval explicitly; measured on the three robots at rest it stays finite up to 0.075 s
#: (the biped diverges at 0.09 s, the monopod at 0.125 s). 1/16 s is the planner tests' tiny
#: solve (5 nodes, 4 substeps) of a 1 s horizon; the shipped tasks use 0.011-0.014 s.
MAX_SUBSTEP = 0.0625
#: rad; the initial angular velocities (root pitch and hinges) times that substep
#: (``INVALID_STATE``): a joint turning faster than this per substep makes the explicit guess
#: diverge (measured: about 1.4 rad for the biped and the half-cheetah; every robot stays finite
#: at 0.5 rad with all velocities at their bounds at once).
MAX_SUBSTEP_ROTATION = 0.5
#: m; |sinusoid amplitude| (``UNKNOWN_TERRAIN``): about one leg length.
MAX_TERRAIN_AMPLITUDE = 1.0
#: m; the shortest sinusoid wavelength (``UNKNOWN_TERRAIN``): about the size of a foot.
MIN_TERRAIN_WAVELENGTH = 0.05
#: m; the longest sinusoid wavelength (``UNKNOWN_TERRAIN``): with the largest amplitude its
#: slope is below 0.7 %.
MAX_TERRAIN_WAVELENGTH = 1000.0


#: ``(constant name, what it bounds, the code of a violation)``, in the order of the docs' table.
LIMITS = (
    ('MAX_SOLVER_OVERRIDES', 'solver overrides per goal or task', 'INVALID_SOLVER_OVERRIDE'),
    ('MAX_OVERRIDE_KEY_LENGTH', 'characters of an override key', 'INVALID_SOLVER_OVERRIDE'),
    ('MAX_OVERRIDE_VALUE_LENGTH', 'characters of an override value',
     'INVALID_SOLVER_OVERRIDE'),
    ('MAX_ID_LENGTH', 'characters of `request_id` or a task `name`', 'INVALID_TASK'),
    ('MAX_WORD_LENGTH', 'characters of a robot name / terrain type',
     'UNKNOWN_ROBOT / UNKNOWN_TERRAIN'),
    ('MAX_ROOT_X', '\\|root x\\| [m]', 'INVALID_STATE'),
    ('MAX_ROOT_HEIGHT', 'root height above z = 0 [m]', 'INVALID_STATE'),
    ('MAX_START_PENETRATION', "depth of the initial state's contact points below the "
     "terrain, and of the root below the terrain's lowest point [m]", 'INVALID_STATE'),
    ('MAX_HINGE_ANGLE', '\\|root pitch\\| and \\|angle\\| of an unlimited hinge [rad]',
     'INVALID_STATE'),
    ('MAX_LINEAR_VELOCITY', '\\|root x / z velocity\\| [m/s]', 'INVALID_STATE'),
    ('MAX_ANGULAR_VELOCITY', '\\|pitch / hinge velocity\\| [rad/s]', 'INVALID_STATE'),
    ('MIN_FINAL_TIME', 'smallest `min_final_time` [s]', 'INVALID_HORIZON'),
    ('MAX_FINAL_TIME', 'largest `max_final_time` [s]', 'INVALID_HORIZON'),
    ('MAX_SUBSTEP', "the initial guess's RK substep, (t_min + t_max) / (2 (nodes - 1) "
     'substeps) [s]', 'INVALID_HORIZON'),
    ('MAX_SUBSTEP_ROTATION', '\\|initial angular velocity\\| times that substep [rad]',
     'INVALID_STATE'),
    ('MAX_TERRAIN_AMPLITUDE', '\\|terrain amplitude\\| [m]', 'UNKNOWN_TERRAIN'),
    ('MIN_TERRAIN_WAVELENGTH', 'shortest terrain wavelength [m]', 'UNKNOWN_TERRAIN'),
    ('MAX_TERRAIN_WAVELENGTH', 'longest terrain wavelength [m]', 'UNKNOWN_TERRAIN'),
)


def limit_text(name):
    """The value of limit ``name`` as the docs' table writes it (``'64'``, ``'0.001'``,
    ``'4π'``)."""
    value = globals()[name]
    if value == MAX_HINGE_ANGLE:
        return '4π'
    return f'{value:g}' if isinstance(value, float) else str(value)


# ------------------------------------------------------------------------------------------------
# bounded text of any value (error messages)
# ------------------------------------------------------------------------------------------------
class _Repr(reprlib.Repr):
    """``reprlib`` with an integer of any size (Python refuses ``repr`` past 4300 digits)."""

    def repr_int(self, x, level):
        if x.bit_length() > 128:
            return f'<an integer of {x.bit_length()} bits>'
        return super().repr_int(x, level)


_REPR = _Repr()
_REPR.maxlevel, _REPR.maxstring, _REPR.maxother = 3, 40, 40


def short_repr(value, limit=60):
    """``repr(value)`` of at most ``limit`` characters for any value: nesting, long containers,
    long strings and huge integers are elided before anything is formatted (the plain ``repr``
    of a deeply nested list raises RecursionError, of a 5000-digit integer ValueError)."""
    try:
        text = _REPR.repr(value)
    except Exception:          # a foreign object whose repr raises
        text = f'<{type(value).__name__}>'
    return text if len(text) <= limit else text[:limit - 3] + '...'
