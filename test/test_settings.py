"""The one settings table (ciscvx_core.config): the dataclasses made from it, the text parser,
the rejection of unknown names, and the ROS parameters generated from it (ciscvx_ros.params)."""
import dataclasses
import math
import sys
import time

import pytest

from ciscvx_core.config import (EXPORTED_SETTINGS, SCP_SETTINGS, SECTIONS, SOLVER_SETTINGS,
                                ScpSettings, SolverSettings, coerce, parse_value)

FLAGS = ('complementarity_average', 'refine_modes', 'clamp_delta')
EXPERIMENTAL = ('complementarity_weight_lambda', 'complementarity_weight_switch',
                'row_scale_complementarity', 'dilation_min', 'eps_path', 'w_time')


# ------------------------------------------------------------------------------------------------
# The table and the dataclasses
# ------------------------------------------------------------------------------------------------
def test_every_solver_settings_field_has_a_table_entry_with_section_and_description():
    fields = dataclasses.fields(SolverSettings)
    assert [f.name for f in fields] == list(SOLVER_SETTINGS)
    defaults = SolverSettings()
    for f in fields:
        spec = SOLVER_SETTINGS[f.name]
        assert spec.name == f.name and spec.section in SECTIONS and spec.description.strip()
        assert f.type is spec.type and f.default == spec.default
        assert type(getattr(defaults, f.name)) is spec.type
        if spec.type is bool:
            assert spec.range is None
        else:
            assert spec.lo <= spec.default <= spec.hi
    assert {s.section for s in SOLVER_SETTINGS.values()} == set(SECTIONS)


def test_scp_settings_are_the_scp_section_plus_the_internal_fixed_delta():
    names = [f.name for f in dataclasses.fields(ScpSettings)]
    assert names == [s.name for s in SCP_SETTINGS] + ['fixed_delta']
    assert all(s.section == 'scp' for s in SCP_SETTINGS)
    assert 'fixed_delta' not in SOLVER_SETTINGS          # internal, not a user setting
    scp = ScpSettings()
    for s in SCP_SETTINGS:
        assert getattr(scp, s.name) == s.default
    assert SolverSettings().scp() == ScpSettings()
    # one time limit, in the scp section
    assert SOLVER_SETTINGS['time_limit_s'].section == 'scp'
    assert SolverSettings(time_limit_s=5.0).scp().time_limit_s == 5.0


def test_scp_settings_and_solver_settings_validate_by_the_same_ranges():
    for name, bad in [('alpha', 1.0), ('alpha', 1e-7), ('n_stall', 0), ('w_px', 0.0),
                      ('delta_min', 2.0), ('homotopy_floor_ep', -1.0), ('eps_px', math.nan)]:
        with pytest.raises(ValueError, match=name):
            ScpSettings(**{name: bad})
        with pytest.raises(ValueError, match=name):
            SolverSettings(**{name: bad})
    # the refinement runs at the delta Algorithm 1 ended at, which may lie below delta0's range
    assert ScpSettings(delta0=1e-20, fixed_delta=True).delta0 == 1e-20
    with pytest.raises(ValueError, match='delta0'):
        ScpSettings(delta0=1e-20)
    with pytest.raises(ValueError, match='delta0'):
        ScpSettings(delta0=0.0, fixed_delta=True)


def test_experimental_knobs_keep_their_defaults_and_are_accepted_but_not_exported():
    exported = {s.name for s in EXPORTED_SETTINGS}
    for name in EXPERIMENTAL:
        spec = SOLVER_SETTINGS[name]
        assert spec.section == 'experimental' and 'experimental' in spec.description.lower()
        assert name not in exported
    assert {n: SOLVER_SETTINGS[n].default for n in EXPERIMENTAL} == dict(
        complementarity_weight_lambda=1.0, complementarity_weight_switch=0.0,
        row_scale_complementarity=1.0, dilation_min=0.1, eps_path=1e-4, w_time=0.0)
    s = SolverSettings.from_dict({'dilation_min': 0.2, 'eps_path': '1e-3'})
    assert (s.dilation_min, s.eps_path) == (0.2, 1e-3)
    assert exported == {n for n, s in SOLVER_SETTINGS.items() if s.section != 'experimental'}


# ------------------------------------------------------------------------------------------------
# Values
# ------------------------------------------------------------------------------------------------
def test_flags_are_bools_and_accept_true_false_1_0():
    for name in FLAGS:
        assert SOLVER_SETTINGS[name].type is bool
        assert getattr(SolverSettings(), name) is True
        for given, expect in [(True, True), (False, False), (1, True), (0, False),
                              ('true', True), ('False', False), (' TRUE ', True), ('1', True),
                              ('0', False)]:
            assert getattr(SolverSettings.from_dict({name: given}), name) is expect
        for bad in (2, -1, 0.5, 1.0, 'yes', 'on', '', 'none', '2'):
            with pytest.raises(ValueError, match=name):
                SolverSettings.from_dict({name: bad})
    assert SolverSettings(refine_modes=0).refine_modes is False
    assert SolverSettings(clamp_delta=0).scp().clamp_delta is False
    assert SolverSettings(refine_modes=False).as_dict()['refine_modes'] is False


def test_text_is_parsed_by_the_table_type_without_yaml(monkeypatch):
    monkeypatch.setitem(sys.modules, 'yaml', None)      # any YAML import would fail here
    assert parse_value('eps_px', '1e-4') == 1e-4 and type(parse_value('eps_px', '1')) is float
    assert parse_value('nodes', ' 11 ') == 11 and type(parse_value('nodes', '11')) is int
    assert parse_value('max_iterations', '1e3') == 1000
    assert coerce('nodes', 7.0) == 7 and coerce('friction', 1) == 1.0
    for name in ('nodes', 'eps_px', 'refine_modes'):
        with pytest.raises(ValueError, match=name):          # no RecursionError
            parse_value(name, '[' * 2000)
        with pytest.raises(ValueError, match=name):
            parse_value(name, '{a: [1, 2]}')
    for text in ('1.5', '2.5e0', 'seven', 'True'):
        with pytest.raises(ValueError, match='nodes'):
            parse_value('nodes', text)
    for text in ('inf', '-inf', 'nan', '.inf', '.nan', '1e999', '9' * 5000, 'abc'):
        with pytest.raises(ValueError, match='eps_px'):
            parse_value('eps_px', text)
        with pytest.raises(ValueError, match='nodes'):
            parse_value('nodes', text)
    with pytest.raises(ValueError, match=r'outside \[3, 200\]'):
        parse_value('nodes', '201')
    with pytest.raises(ValueError, match=r'outside \[1e-06, 0.999999999\]'):
        parse_value('alpha', '1')
    with pytest.raises(ValueError, match='nodes'):           # bools are no numbers
        coerce('nodes', True)
    with pytest.raises(ValueError, match='unknown solver setting'):
        parse_value('nodez', '1')


def test_string_overrides_go_through_from_dict_and_replace():
    s = SolverSettings.from_dict({'nodes': '9', 'eps_px': '1e-5', 'refine_modes': 'false'})
    assert s == SolverSettings(nodes=9, eps_px=1e-5, refine_modes=False)
    assert s.replace(nodes='11').nodes == 11
    with pytest.raises(ValueError, match='delta_min'):
        SolverSettings.from_dict({'delta_min': '5'})       # must stay below delta0 = 1


def test_unknown_names_are_rejected_quickly_with_close_matches():
    with pytest.raises(ValueError, match='did you mean nodes'):
        SolverSettings.from_dict({'nodez': 3})
    many = {f'unknown_{i}': '1' for i in range(100000)}
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match='and 99995 more') as exc:
        SolverSettings.from_dict(many)
    assert time.perf_counter() - t0 < 0.5
    assert len(str(exc.value)) < 400
    with pytest.raises(ValueError, match='unknown solver setting'):
        SolverSettings.from_dict({('x' * 10000): 1, 3: 1})


# ------------------------------------------------------------------------------------------------
# ROS parameters (ciscvx_ros.params)
# ------------------------------------------------------------------------------------------------
def test_ros_parameters_are_typed_ranged_and_leave_out_the_experimental_ones(ros):
    from rcl_interfaces.msg import ParameterType
    from rclpy.parameter import Parameter

    from ciscvx_ros import params
    node = ros.node('settings_probe')
    params.declare_solver_parameters(node)
    kinds = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
             float: ParameterType.PARAMETER_DOUBLE}
    for name, spec in SOLVER_SETTINGS.items():
        pname = params.SOLVER_PREFIX + name
        assert node.has_parameter(pname) == spec.exported, name
        if not spec.exported:
            continue
        desc = node.describe_parameter(pname)
        assert desc.type == kinds[spec.type], name
        value = node.get_parameter(pname).value
        assert type(value) is spec.type and value == spec.default
        if spec.type is bool:
            assert not desc.integer_range and not desc.floating_point_range
        else:
            rng = desc.integer_range if spec.type is int else desc.floating_point_range
            assert (rng[0].from_value, rng[0].to_value) == spec.range
            assert spec.range_text in desc.description
    assert params.solver_settings(node) == SolverSettings()
    changed = [Parameter('solver.refine_modes', value=False), Parameter('solver.nodes', value=9)]
    assert params.solver_settings(node, changed) == SolverSettings(refine_modes=False, nodes=9)
