"""ROS parameter declarations shared by the nodes.

The solver's types, defaults, ranges and descriptions live in the core's one table
(``ciscvx_core.config.SOLVER_SETTINGS``); :func:`declare_solver_parameters` turns each exported
setting (every section but ``experimental``) into a ROS parameter ``solver.<name>``: an int or a
double with its range, or a bool, so ``ros2 param describe`` shows the same facts the core
validates.
"""
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)

SOLVER_PREFIX = 'solver.'


def descriptor(description, *, type_=None, lo=None, hi=None, read_only=False,
               choices=None):
    """A ``ParameterDescriptor`` with an optional numeric range (inclusive) and choices text."""
    if choices:
        description = f'{description} (one of: {", ".join(choices)})'
    d = ParameterDescriptor(description=description, read_only=read_only)
    if type_ is not None:
        d.type = type_
    if lo is not None and type_ == ParameterType.PARAMETER_DOUBLE:
        d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi),
                                                     step=0.0)]
    elif lo is not None and type_ == ParameterType.PARAMETER_INTEGER:
        d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    return d


def declare(node, name, default, description, **kwargs):
    """Declare one parameter (type from ``default``) and return its value."""
    type_ = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
             float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}.get(
        type(default), ParameterType.PARAMETER_STRING_ARRAY)
    return node.declare_parameter(
        name, default, descriptor(description, type_=type_, **kwargs)).value


def declare_solver_parameters(node):
    """Declare ``solver.<name>`` for every exported setting (type, default and range from the
    core's table; bools as ``PARAMETER_BOOL``)."""
    from ciscvx_core.config import EXPORTED_SETTINGS
    for spec in EXPORTED_SETTINGS:
        if spec.type is bool:
            declare(node, SOLVER_PREFIX + spec.name, spec.default, spec.description)
        else:
            declare(node, SOLVER_PREFIX + spec.name, spec.default,
                    f'{spec.description} {spec.range_text}', lo=spec.lo, hi=spec.hi)


def solver_values(node, changed=None):
    """``{name: value}`` of the node's ``solver.*`` parameters, with ``changed`` (a list of
    ``rclpy.parameter.Parameter``) applied on top."""
    from ciscvx_core.config import EXPORTED_SETTINGS
    values = {s.name: node.get_parameter(SOLVER_PREFIX + s.name).value
              for s in EXPORTED_SETTINGS}
    for p in changed or ():
        if p.name.startswith(SOLVER_PREFIX):
            values[p.name[len(SOLVER_PREFIX):]] = p.value
    return values


def solver_settings(node, changed=None):
    """Validated ``SolverSettings`` of the node's parameters (ValueError with the reason)."""
    from ciscvx_core.config import SolverSettings
    return SolverSettings.from_dict(solver_values(node, changed))
