"""The Plotly figures of a plan (ciscvx_core.plots) on a small synthetic plan."""
import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from ciscvx_core import plots
from ciscvx_core.dynamics.terrain import Terrain
from ciscvx_core.io.outputs import write_npz
from ciscvx_core.plan import Plan
from ciscvx_core.plots import _data

N, NC, LINKS, NU, SUB = 5, 2, 3, 2, 9
IMPACT_NODES = (1, 3)            # nodes where some contact has an impact (pre + post samples)
MODES = np.array([[1, 0], [2, 1], [0, 0], [1, 2]], dtype=np.uint8)   # (N-1, NC)
LINK_LEN = np.array([0.5, 0.45, 0.45])


def _segments(xmax):
    """(M, links, 2, 2) endpoints c -/+ (L/2) R(theta) e_z, R = [[c, s], [-s, c]]."""
    M = xmax.shape[0]
    X = xmax.reshape(M, LINKS, 3)
    c, s = np.cos(X[..., 2]), np.sin(X[..., 2])
    axis = np.stack([s, c], axis=-1) * (LINK_LEN / 2.0)[None, :, None]
    centre = X[..., :2]
    return np.stack([centre - axis, centre + axis], axis=2)


def make_arrays(seed=0):
    """The arrays of a ``solution.npz`` as the solve of before this Plan wrote them (README keys),
    with the fine-grid indices of the pre- and post-impact sample of each node."""
    rng = np.random.default_rng(seed)
    t_nodes = np.linspace(0.0, 0.4, N)
    t, pre, post = [], [], []
    for k in range(N):
        pre.append(len(t))
        t.append(t_nodes[k])
        if k in IMPACT_NODES:
            t.append(t_nodes[k])
        post.append(len(t) - 1)
        if k < N - 1:
            t.extend(np.linspace(t_nodes[k], t_nodes[k + 1], SUB + 1)[1:-1])
    t = np.asarray(t)
    M = t.size
    x = 0.2 * t / t[-1] + 0.01 * rng.normal(size=M)
    xmax = np.zeros((M, 3 * LINKS))
    for j in range(LINKS):
        xmax[:, 3 * j] = x + 0.05 * j
        xmax[:, 3 * j + 1] = 0.9 - 0.35 * j + 0.02 * rng.normal(size=M)
        xmax[:, 3 * j + 2] = 0.3 * rng.normal(size=M)
    for k in IMPACT_NODES:     # the post-impact sample differs from the pre-impact one
        xmax[post[k], 2::3] += 0.5
    impact = np.zeros((N, NC), dtype=bool)
    impact[IMPACT_NODES[0], 0] = impact[IMPACT_NODES[1], 1] = True
    segs = _segments(xmax)
    sol = dict(
        robot=np.array('biped'), terrain=np.array(json.dumps(
            {'kind': 'sinusoid', 'amplitude': 0.05, 'wavelength': 1.0})),
        joint_names=np.array(['rootx', 'rootz', 'rooty', 'hip', 'knee']),
        actuator_names=np.array(['hip', 'knee']), t_nodes=t_nodes, t=t,
        qpos=rng.normal(size=(M, 5)), qvel=rng.normal(size=(M, 5)), qacc=rng.normal(size=(M, 5)),
        ctrl=rng.normal(size=(M, NU)), tau=rng.normal(size=(M, NU)),
        contact_body=np.array(['shin_left', 'shin_right']), contact_local=rng.normal(size=(NC, 3)),
        contact_force=rng.normal(size=(M, NC, 2)), contact_impulse=rng.normal(size=(N, NC, 2)),
        sd=np.abs(rng.normal(size=(M, NC))), xmax=xmax, contact_point=segs[:, 1:, 1, :],
        contact_vt=rng.normal(size=(M, NC)), gamma=np.abs(rng.normal(size=(M, NC))),
        friction_margin=np.abs(rng.normal(size=(M, NC))), contact_mode=MODES, impact=impact,
        link_names=np.array(['torso', 'shin_left', 'shin_right']), link_segments=segs,
        com=xmax[:, :2] + 0.01)
    return sol, np.asarray(pre), np.asarray(post)


NAMES = ('joint_names', 'actuator_names', 'contact_body', 'link_names', 'contact_names')


def plan_of(arrays):
    """The :class:`Plan` holding ``arrays`` (names as tuples, the terrain JSON parsed)."""
    fields = {f: None for f in Plan.__dataclass_fields__}
    for key, value in arrays.items():
        if key in NAMES:
            fields[key] = tuple(str(v) for v in value)
        elif key in ('robot', 'mjcf_path'):
            fields[key] = str(value)
        elif key == 'terrain':
            fields[key] = Terrain(**json.loads(str(value)))
        else:
            fields[key] = value
    return Plan(**fields)


def make_solution(seed=0):
    sol, pre, post = make_arrays(seed)
    return plan_of(sol), pre, post


HISTORY = [dict(iteration=i, delta=10.0 ** -i, J_px=j, J_ep=e, cost=c)
           for i, (j, e, c) in enumerate([(1.0, 0.5, 3.0), (1e-3, 0.0, -1.0), (0.0, 1e-6, -2.5),
                                          (1e-9, 1e-9, -2.6)], start=1)]


@pytest.fixture(scope='module')
def data():
    sol, pre, post = make_solution()
    return sol, pre, post, plots.build_figures(sol, HISTORY)


def _shapes(fig, name=None):
    return [s for s in fig.layout.shapes if name is None or s.name == name]


def test_node_indices_pick_post_impact_sample(data):
    sol, pre, post, _ = data
    assert len(sol.t) == 4 * (SUB - 1) + N + len(IMPACT_NODES)
    np.testing.assert_array_equal(_data.node_fine_indices(sol.t, sol.t_nodes), post)
    np.testing.assert_array_equal(
        _data.node_fine_indices(sol.t, sol.t_nodes, post_impact=False), pre)
    assert np.all(post[list(IMPACT_NODES)] == pre[list(IMPACT_NODES)] + 1)
    # off-grid node times fall back to the nearest sample
    np.testing.assert_array_equal(_data.node_fine_indices([0.0, 1.0, 2.0], [0.9, 2.4]), [1, 2])


def test_build_figures_names_and_order(data):
    figs = data[3]
    assert tuple(figs) == plots.FIGURE_NAMES
    for name, fig in figs.items():
        assert fig.layout.title.text, name
        assert len(fig.data) > 0, name


def test_gait_figure(data):
    sol, pre, post, figs = data
    fig = figs['gait']
    names = [tr.name for tr in fig.data]
    nodes = [tr for tr in fig.data if tr.legendgroup == 'nodes']
    assert len(nodes) == N
    # terrain + intermediate poses + N node poses + root COM + NC contacts + impacts + COM
    assert len(fig.data) == 1 + 1 + N + 1 + NC + 1 + 1, names
    assert names[0].startswith('terrain (sinusoid)')
    for k, tr in enumerate(nodes):      # each node pose is the post-impact sample
        seg = sol.link_segments[post[k]]
        xs = np.array([v for v in tr.x if v is not None])
        zs = np.array([v for v in tr.y if v is not None])
        np.testing.assert_allclose(xs, seg[:, :, 0].ravel())
        np.testing.assert_allclose(zs, seg[:, :, 1].ravel())
        if k in IMPACT_NODES:
            assert not np.allclose(xs, sol.link_segments[pre[k]][:, :, 0].ravel())
    ghost = fig.data[names.index('intermediate poses')]
    assert ghost.opacity < min(tr.opacity for tr in nodes)
    assert sum(v is None for v in ghost.x) == 2 * (N - 1) * LINKS   # 2 poses per interval
    root = fig.data[names.index('root link COM')]
    np.testing.assert_allclose(root.x, sol.xmax[:, 0])
    np.testing.assert_allclose(root.y, sol.xmax[:, 1])
    assert root.line.color == plots.figures.ROOT_COM_COLOR
    contacts = [tr for tr in fig.data if tr.name.startswith('contact ')]
    assert len(contacts) == NC
    for c, tr in enumerate(contacts):
        assert tr.line.color == plots.figures.CONTACT_COLOR
        np.testing.assert_allclose(tr.y, sol.contact_point[:, c, 1])
    imp = fig.data[names.index('impacts')]
    assert len(imp.x) == int(sol.impact.sum())
    # terrain follows z = A sin(2 pi x / wavelength) on its upper edge
    terr = fig.data[0]
    xt, zt = np.asarray(terr.x[:400]), np.asarray(terr.y[:400])
    np.testing.assert_allclose(zt, 0.05 * np.sin(2 * np.pi * xt), atol=1e-12)
    assert fig.layout.yaxis.scaleanchor == 'x' and fig.layout.yaxis.scaleratio == 1


@pytest.mark.parametrize('name, per_contact', [('contact_forces', 4), ('friction', 3)])
def test_contact_figures_traces_and_shading(data, name, per_contact):
    sol, _, _, figs = data
    fig = figs[name]
    assert len(fig.data) == per_contact * NC
    shapes = _shapes(fig)
    assert len(shapes) == int((MODES > 0).sum()) == 5
    slip = _shapes(fig, 'sustained contact (slip)')
    stick = _shapes(fig, 'sustained contact (stick)')
    assert len(slip) == int((MODES == 2).sum()) and len(stick) == int((MODES == 1).sum())
    assert slip[0].fillcolor != stick[0].fillcolor
    assert sum(bool(s.showlegend) for s in shapes) == 2
    t_nodes = sol.t_nodes
    spans = sorted((s.xref, s.x0, s.x1) for s in shapes)
    expected = sorted((fig.data[per_contact * c].xaxis, t_nodes[k], t_nodes[k + 1])
                      for k, c in zip(*np.nonzero(MODES)))
    assert spans == expected
    # traces of contact c live on that contact's row
    for c in range(NC):
        rows = {tr.xaxis for tr in fig.data[per_contact * c:per_contact * (c + 1)]}
        assert len(rows) == 1


def test_contact_forces_values(data):
    sol, _, _, figs = data
    fig = figs['contact_forces']
    by_name = {}
    for tr in fig.data:
        by_name.setdefault(tr.name, []).append(tr)
    assert set(by_name) == {'normal force φ<sub>n</sub>', 'tangential force φ<sub>t</sub>',
                            'normal impulse Φ<sub>n</sub>', 'tangential impulse Φ<sub>t</sub>'}
    for c in range(NC):
        np.testing.assert_allclose(by_name['normal force φ<sub>n</sub>'][c].y,
                                   sol.contact_force[:, c, 1])
        np.testing.assert_allclose(by_name['tangential force φ<sub>t</sub>'][c].y,
                                   sol.contact_force[:, c, 0])
        stem = by_name['normal impulse Φ<sub>n</sub>'][c]
        np.testing.assert_allclose(stem.y[1::3], sol.contact_impulse[:, c, 1])
        np.testing.assert_allclose(stem.x[1::3], sol.t_nodes)
        assert stem.yaxis != by_name['normal force φ<sub>n</sub>'][c].yaxis   # right axis


def test_convergence_figure_log_floor():
    fig = plots.convergence_figure(HISTORY)
    names = [tr.name.split(' ')[0] for tr in fig.data]
    assert names == ['δ', 'J<sub>px</sub>', 'J<sub>ep</sub>', 'cost']
    assert fig.layout.yaxis.type == 'log' and fig.layout.yaxis2.type != 'log'
    floor = 1e-11      # 1e-2 x the smallest positive value (1e-9)
    jpx = np.asarray(fig.data[1].y)
    assert np.all(jpx > 0) and jpx[2] == pytest.approx(floor)
    np.testing.assert_allclose(fig.data[1].customdata, [h['J_px'] for h in HISTORY])
    assert list(fig.data[1].marker.symbol).count('triangle-down-open') == 1
    np.testing.assert_allclose(fig.data[3].y, [h['cost'] for h in HISTORY])
    np.testing.assert_allclose(fig.data[0].x, [1, 2, 3, 4])
    empty = plots.convergence_figure([])
    assert len(empty.data) == 0 and empty.layout.annotations


def test_joint_torques_figure(data):
    sol, _, _, figs = data
    fig = figs['joint_torques']
    assert [tr.name for tr in fig.data] == ['hip', 'knee']
    np.testing.assert_allclose(fig.data[1].y, sol.tau[:, 1])
    lines = _shapes(fig, 'node')
    assert len(lines) == N
    np.testing.assert_allclose([s.x0 for s in lines], sol.t_nodes)


def test_write_figures_standalone_html(tmp_path, data):
    sol = data[0]
    write_npz(sol, tmp_path / 'solution.npz')
    loaded = plots.load_solution(tmp_path / 'solution.npz')
    paths = plots.write_figures(tmp_path / 'figs', loaded, HISTORY)
    assert [os.path.basename(p) for p in paths] == [n + '.html' for n in plots.FIGURE_NAMES]
    for p in paths:
        assert os.path.isfile(p)
        text = open(p, encoding='utf-8').read()
        assert text.lstrip().lower().startswith('<html')
        assert os.path.getsize(p) > 1_000_000          # plotly.js embedded
        assert 'Plotly.newPlot' in text and 'plotly.js v' in text.lower()
        assert not re.search(r'<script[^>]*\bsrc\s*=', text)   # nothing fetched from a CDN
    gait = open(paths[0], encoding='utf-8').read()
    assert 'root link COM' in gait and 'node 4 (t = 0.400 s)' in gait


def test_inconsistent_plan_rejected(data):
    sol = data[0]
    with pytest.raises(ValueError, match='contact_mode'):
        plots.build_figures(sol.replace(contact_mode=MODES[:2]), HISTORY)
    with pytest.raises(ValueError, match='t_nodes'):
        plots.build_figures(sol.replace(t_nodes=None), HISTORY)
    with pytest.raises(ValueError, match='xmax'):
        plots.build_figures(sol.replace(xmax=None), HISTORY)
    with pytest.raises(TypeError, match='Plan'):
        plots.build_figures(make_arrays()[0], HISTORY)


def test_import_is_lazy():
    code = ('import sys, ciscvx_core.plots as p; '
            'assert "plotly" not in sys.modules, sorted(m for m in sys.modules if "plotly" in m); '
            'print(p.FIGURE_NAMES)')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr


def test_cli_writes_figures(tmp_path, data, capsys):
    from ciscvx_core.plots.__main__ import main
    write_npz(data[0], tmp_path / 'solution.npz')
    (tmp_path / 'history.json').write_text(json.dumps({'history': HISTORY}))
    assert main([str(tmp_path / 'solution.npz'), str(tmp_path / 'out'),
                 '--history', str(tmp_path / 'history.json'), '--intermediate', '0']) == 0
    printed = capsys.readouterr().out.split()
    assert sorted(os.path.basename(p) for p in printed) == sorted(
        n + '.html' for n in plots.FIGURE_NAMES)
    assert all(os.path.getsize(p) > 1_000_000 for p in printed)
    assert 'virtual-control penalty' in (tmp_path / 'out' / 'convergence.html').read_text()
