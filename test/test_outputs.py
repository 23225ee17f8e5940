"""solution.npz <-> Plan (ciscvx_core.io.outputs): the round trip and the files of before."""
import json
import os

import numpy as np
import pytest

from ciscvx_core.io.outputs import NPZ_KEYS, npz_arrays, read_npz, write_npz
from ciscvx_core.plan import Plan
from conftest import REPO
from test_plots import make_arrays, plan_of


def full_plan():
    """The synthetic plan of test_plots with every field set (effort too)."""
    plan = plan_of(make_arrays(seed=4)[0])
    M = plan.t.size
    return plan.replace(mjcf_path='/robots/biped.xml', contact_names=('left', 'right'),
                        effort=np.arange(M * 5, dtype=float).reshape(M, 5))


def assert_same(a, b, skip=()):
    for name in Plan.__dataclass_fields__:
        if name in skip:
            continue
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, np.ndarray):
            assert isinstance(y, np.ndarray) and x.dtype == y.dtype, name
            assert np.array_equal(x, y), name
        else:
            assert x == y, (name, x, y)


def test_write_then_read_gives_the_plan_back_field_for_field(tmp_path):
    plan = full_plan()
    write_npz(plan, tmp_path / 'solution.npz')
    back = read_npz(tmp_path / 'solution.npz')
    assert_same(plan, back, skip=('effort',))
    assert back.effort is None                   # not part of solution.npz
    with np.load(tmp_path / 'solution.npz') as npz:
        assert list(npz.files) == list(NPZ_KEYS)
        assert str(npz['robot']) == 'biped' and npz['joint_names'].dtype.kind == 'U'
        assert json.loads(str(npz['terrain'])) == dict(kind='sinusoid', amplitude=0.05,
                                                       wavelength=1.0)


def test_an_npz_of_before_reads_as_a_plan(tmp_path):
    """The arrays as ``np.savez(**solution_arrays(result))`` wrote them (the README's keys, here
    without ``mjcf_path`` and ``contact_names``): every key lands in the field of its name."""
    arrays = make_arrays(seed=2)[0]
    np.savez(tmp_path / 'old.npz', **arrays)
    plan = read_npz(tmp_path / 'old.npz')
    for key, value in arrays.items():
        got = getattr(plan, key)
        if key in ('robot',):
            assert got == str(value)
        elif key == 'terrain':
            assert (got.kind, got.amplitude, got.wavelength) == ('sinusoid', 0.05, 1.0)
        elif value.dtype.kind == 'U':
            assert got == tuple(value.tolist()), key
        else:
            np.testing.assert_array_equal(got, value, err_msg=key)
    assert plan.mjcf_path is None and plan.contact_names is None and plan.effort is None
    assert plan.at(0.0)[0].shape == (5,)


def test_fields_that_are_none_are_not_written(tmp_path):
    plan = full_plan().replace(qacc=None, com=None, terrain=None)
    arrays = npz_arrays(plan)
    assert not {'qacc', 'com', 'terrain', 'effort'} & set(arrays)
    write_npz(plan, tmp_path / 's.npz')
    back = read_npz(tmp_path / 's.npz')
    assert back.qacc is None and back.com is None and back.terrain is None


def test_read_npz_rejects_inconsistent_arrays(tmp_path):
    arrays = make_arrays()[0]
    arrays['sd'] = arrays['sd'][:-1]
    np.savez(tmp_path / 'bad.npz', **arrays)
    with pytest.raises(ValueError, match='sd'):
        read_npz(tmp_path / 'bad.npz')


def test_the_demo_prints_the_phase_profile_of_the_summary():
    from ciscvx_ros.demo import phase_profile_text
    with open(os.path.join(REPO, 'benchmarks', 'results', 'solve', 'monopod_reduced',
                           'summary.json')) as f:
        profile = json.load(f)['profile']
    text = phase_profile_text(profile)
    for name in ('descent', 'tail', 'refine'):
        assert f'{name} {profile["phases"][name]["iterations"]} it' in text
    assert f'{profile["updates"]["shrink"]} shrink' in text
    assert text.endswith(profile['algorithm1_end'])
