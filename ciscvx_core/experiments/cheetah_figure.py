"""Side-by-side figures of the HalfCheetah study (like the paper's Fig. 4).

* ``cheetah.html``: Plotly, self-contained — root x, torso pitch, torso height and foot contacts
  over time for each rollout (and the plan's reference), plus the baseline's distance–torque
  trade-off curves with the tracked result placed on them;
* ``cheetah_frames.png``: rendered snapshots (``mujoco.Renderer``, MUJOCO_GL=egl) of each gait,
  one row per rollout, every 0.4 s.
"""
import os

import numpy as np

from . import cheetah_env as ce

LABELS = {'ps_baseline': 'PS baseline (standalone reward)',
          'ci_scvx_tracked': 'CI-SCvx plan tracked'}
TRACKERS = {'mpc': 'iLQR MPC', 'ps': 'PS'}
COLORS = {'ps_baseline': '#d62728', 'ci_scvx_tracked': '#1f77b4'}


def _label(name, result):
    lab = LABELS.get(name, name)
    if name == 'ci_scvx_tracked':
        t = result['ci_scvx_tracked']
        lab += f' by {TRACKERS.get(t.get("tracker", "ps"), t.get("tracker"))}'
        if not t.get('converged'):
            lab += ' (NOT CONVERGED: best iterate)'
    return lab


def plotly_figure(result, traces, plan=None):
    from plotly.subplots import make_subplots
    import plotly.graph_objects as go
    fig = make_subplots(rows=3, cols=2, subplot_titles=(
        'root x (m)', 'torso pitch (rad)', 'torso height (m)', 'foot contacts (back / front)',
        'baseline sweep: distance vs torque cost', 'baseline sweep: distance vs env reward'),
        vertical_spacing=0.09)
    for i, (name, tr) in enumerate(traces.items()):
        lab, c = _label(name, result), COLORS.get(name)
        t = tr['t']
        fig.add_trace(go.Scatter(x=t, y=tr['qpos'][:, 0], name=lab, line=dict(color=c),
                                 legendgroup=name), 1, 1)
        fig.add_trace(go.Scatter(x=t, y=tr['qpos'][:, 2], showlegend=False,
                                 line=dict(color=c), legendgroup=name), 1, 2)
        fig.add_trace(go.Scatter(x=t, y=tr['height'], showlegend=False, line=dict(color=c),
                                 legendgroup=name), 2, 1)
        contact = tr['foot_clearance'] < ce.CONTACT_EPS
        for j, foot in enumerate(ce.FEET):
            y0 = 2 * i + j
            tt = t[1:][contact[:, j]]
            fig.add_trace(go.Scatter(x=tt, y=np.full(tt.shape, y0), mode='markers',
                                     marker=dict(color=c, symbol='square', size=6),
                                     showlegend=False, legendgroup=name,
                                     hovertext=f'{name} {foot}'), 2, 2)
    if plan is not None:
        tp = np.asarray(plan.t)
        fig.add_trace(go.Scatter(x=tp, y=np.asarray(plan.qpos)[:, 0], name='CI-SCvx plan',
                                 line=dict(color='#1f77b4', dash='dot')), 1, 1)
        fig.add_trace(go.Scatter(x=tp, y=np.asarray(plan.qpos)[:, 2], showlegend=False,
                                 line=dict(color='#1f77b4', dash='dot')), 1, 2)
    sweeps = result['ps_baseline'].get('sweep', {})
    marks = {'noise': 'circle', 'ctrl': 'diamond'}
    for name, rows in sweeps.items():
        rows = sorted(rows, key=lambda r: r['distance_m'])
        text = [f'{name}={r["value"]:g}' for r in rows]
        kw = dict(mode='lines+markers+text', text=text, textposition='top center',
                  marker=dict(symbol=marks.get(name, 'circle'), size=8))
        fig.add_trace(go.Scatter(x=[r['distance_m'] for r in rows],
                                 y=[r['torque_cost'] for r in rows],
                                 error_y=dict(array=[r['torque_cost_std'] for r in rows]),
                                 error_x=dict(array=[r['distance_m_std'] for r in rows]),
                                 name=f'baseline sweep: {name}', **kw), 3, 1)
        fig.add_trace(go.Scatter(x=[r['distance_m'] for r in rows],
                                 y=[r['env_reward'] for r in rows], showlegend=False,
                                 **kw), 3, 2)
    t = result['ci_scvx_tracked']
    body = t if t.get('converged') else t.get('unconverged_best_iterate')
    if body:
        lab = _label('ci_scvx_tracked', result)
        s = body['all_seeds']
        for col, key in ((1, 'torque_cost'), (2, 'env_reward')):
            fig.add_trace(go.Scatter(x=[s['distance_m']], y=[s[key]], mode='markers',
                                     marker=dict(symbol='star', size=14, color='#1f77b4'),
                                     name=lab if col == 1 else None, showlegend=col == 1),
                          3, col)
    fig.update_xaxes(title_text='t (s)', row=1)
    fig.update_xaxes(title_text='t (s)', row=2)
    fig.update_xaxes(title_text='distance (m)', row=3)
    fig.update_yaxes(title_text='torque cost (N²m²s)', row=3, col=1)
    fig.update_yaxes(title_text='env reward', row=3, col=2)
    names = [f'{n} {f}' for n in traces for f in ce.FEET]
    fig.update_yaxes(tickvals=list(range(len(names))), ticktext=names, row=2, col=2)
    fig.update_layout(height=1100, width=1200,
                      title='HalfCheetah-v5, 3.2 s: predictive-sampling baseline vs tracking of '
                      'the CI-SCvx plan (scored by the env)')
    return fig


def render_frames(traces, times=None, size=(200, 260)):
    """(rows, H, W·n, 3) uint8 images: one row per trace, snapshots at ``times``."""
    import mujoco
    m = mujoco.MjModel.from_xml_path(ce.xml_path())
    d = mujoco.MjData(m)
    h, w = size
    times = np.arange(0.0, 3.2 + 1e-9, 0.4) if times is None else np.asarray(times)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    cam.trackbodyid = m.body('torso').id
    cam.distance, cam.elevation, cam.azimuth = 2.6, -5.0, 90.0
    rows = []
    with mujoco.Renderer(m, h, w) as r:
        for tr in traces.values():
            imgs = []
            for t in times:
                k = int(np.argmin(np.abs(tr['t'] - t)))
                d.qpos[:] = tr['qpos'][k]
                d.qvel[:] = tr['qvel'][k]
                mujoco.mj_forward(m, d)
                r.update_scene(d, camera=cam)
                imgs.append(r.render().copy())
            rows.append(np.concatenate(imgs, axis=1))
    return np.stack(rows)


def _label_rows(frames, labels):
    """Write each row's label into its top-left corner (Pillow, when installed)."""
    try:
        from PIL import Image, ImageDraw
    except ImportError:
        return frames
    out = []
    for f, lab in zip(frames, labels):
        im = Image.fromarray(f)
        draw = ImageDraw.Draw(im)
        draw.rectangle([0, 0, 8 + 6 * len(lab), 16], fill=(255, 255, 255))
        draw.text((4, 3), lab, fill=(0, 0, 0))
        out.append(np.asarray(im))
    return np.stack(out)


def write_figures(out_dir, result, traces, plan=None):
    """Write ``cheetah.html`` and ``cheetah_frames.png``; returns the paths written."""
    written = []
    html = os.path.join(out_dir, 'cheetah.html')
    plotly_figure(result, traces, plan).write_html(html, include_plotlyjs=True)
    written.append(html)
    frames = render_frames(traces)
    frames = _label_rows(frames, [_label(n, result) for n in traces])
    import imageio.v3 as iio
    gap = np.full((frames.shape[0], 6) + frames.shape[2:], 255, dtype=np.uint8)
    img = np.concatenate([np.concatenate([f, g], axis=0) for f, g in zip(frames, gap)], axis=0)
    png = os.path.join(out_dir, 'cheetah_frames.png')
    iio.imwrite(png, img)
    written.append(png)
    return written
