"""Plotly figures of a CI-SCvx solution, after the paper's Figs. 2-3 (Sec. VI).

Every builder takes a :class:`~ciscvx_core.plan.Plan` (the solve's, or ``io.outputs.read_npz``
of a ``solution.npz``) or the SCP history and returns a ``plotly.graph_objects.Figure``; plotly
is imported inside the functions only.
"""
import numpy as np

from . import _data as D

#: File stems of the figures, in the order :func:`build_figures` returns them.
FIGURE_NAMES = ('gait', 'contact_forces', 'friction', 'convergence', 'joint_torques')

ROOT_COM_COLOR = '#ff7f0e'            # orange, as in Figs. 2a/3a
CONTACT_COLOR = '#00bcd4'             # cyan
CONTACT_DASHES = ('solid', 'dash', 'dot', 'dashdot', 'longdash', 'longdashdot')
TERRAIN_COLOR = '#8d6e63'
STICK_FILL = 'rgba(128, 128, 128, 0.22)'   # light gray: sustained contact, sticking
SLIP_FILL = 'rgba(60, 60, 60, 0.45)'       # dark gray: sustained contact, slipping
SHADE_NAMES = {D.MODE_STICK: 'sustained contact (stick)', D.MODE_SLIP: 'sustained contact (slip)'}
TEMPLATE = 'plotly_white'


def _robot(plan):
    return str(plan.robot or 'robot')


def _pose_xy(segments):
    """x, z lists drawing every link segment of one pose (links, 2, 2), None-separated."""
    xs, zs = [], []
    for seg in np.asarray(segments, dtype=float):
        xs += [seg[0, 0], seg[1, 0], None]
        zs += [seg[0, 1], seg[1, 1], None]
    return xs, zs


def _shade_contact(fig, plan, contact, row, shown):
    """Gray rectangles over the node intervals where ``contact`` is in sustained contact.

    ``shown`` (a set of modes) makes each mode appear once in the legend. Returns the count.
    """
    intervals = D.contact_intervals(plan, contact)
    for t0, t1, mode in intervals:
        mode = D.MODE_SLIP if mode >= D.MODE_SLIP else D.MODE_STICK
        fig.add_vrect(x0=t0, x1=t1, row=row, col=1, layer='below', line_width=0,
                      fillcolor=SLIP_FILL if mode == D.MODE_SLIP else STICK_FILL,
                      name=SHADE_NAMES[mode], legendgroup='shade-%d' % mode,
                      showlegend=mode not in shown)
        shown.add(mode)
    return len(intervals)


def _hover(symbol, unit, label):
    return 't = %%{x:.3f} s<br>%s = %%{y:.4g} %s<extra>%s</extra>' % (symbol, unit, label)


def _stems(t, values):
    """x, y, marker sizes of a stem plot (vertical lines from 0 with a marker at the tip)."""
    xs, ys, sizes = [], [], []
    for ti, vi in zip(np.asarray(t, dtype=float), np.asarray(values, dtype=float)):
        xs += [ti, ti, None]
        ys += [0.0, vi, None]
        sizes += [0, 8, 0]
    return xs, ys, sizes


def gait_figure(plan, intermediate_per_interval=2):
    """Fig. 2a/3a: terrain, link segments at the nodes (post-impact sample of an impact node) and
    a few faint intermediate poses, the root-link COM trace (orange) and contact traces (cyan)."""
    import plotly.colors as pc
    import plotly.graph_objects as go

    sol = D.check_plan(plan)
    t, t_nodes = np.asarray(sol.t, dtype=float), np.asarray(sol.t_nodes, dtype=float)
    xmax = np.asarray(sol.xmax, dtype=float)
    segs = sol.link_segments
    cpts = sol.contact_point
    labels = D.contact_labels(sol)
    node_idx = D.node_fine_indices(t, t_nodes)
    fig = go.Figure()

    xs = [xmax[:, 0]]
    zs = [xmax[:, 1]]
    if segs is not None:
        xs.append(segs[..., 0].ravel())
        zs.append(segs[..., 1].ravel())
    if cpts is not None:
        xs.append(cpts[..., 0].ravel())
        zs.append(cpts[..., 1].ravel())
    xall = np.concatenate(xs)
    xall = xall[np.isfinite(xall)]
    lo, hi = (float(xall.min()), float(xall.max())) if xall.size else (-1.0, 1.0)
    pad = 0.1 * max(hi - lo, 0.5)
    xt = np.linspace(lo - pad, hi + pad, 400)
    zt = D.terrain_height(sol, xt)
    zfloor = float(zt.min()) - 0.1 * max(hi - lo, 0.5)
    kind = D.terrain_spec(sol)[0]
    fig.add_trace(go.Scatter(
        x=np.concatenate([xt, xt[::-1]]), y=np.concatenate([zt, np.full_like(xt, zfloor)]),
        mode='lines', fill='toself', fillcolor='rgba(141, 110, 99, 0.25)',
        line=dict(color=TERRAIN_COLOR, width=2), name='terrain (%s)' % kind,
        hoverinfo='skip'))

    if segs is not None:
        ghost = D.intermediate_indices(t, t_nodes, intermediate_per_interval)
        if ghost.size:
            gx, gz = [], []
            for i in ghost:
                px, pz = _pose_xy(segs[i])
                gx += px
                gz += pz
            fig.add_trace(go.Scatter(
                x=gx, y=gz, mode='lines', name='intermediate poses', opacity=0.25,
                line=dict(color='rgb(90, 90, 90)', width=1.5), hoverinfo='skip'))
        n = len(node_idx)
        colors = pc.sample_colorscale('Viridis', np.linspace(0.0, 0.9, n)) if n > 1 \
            else ['#440154']
        for k, i in enumerate(node_idx):
            px, pz = _pose_xy(segs[i])
            fig.add_trace(go.Scatter(
                x=px, y=pz, mode='lines+markers', opacity=0.9,
                line=dict(color=colors[k], width=3), marker=dict(size=4, color=colors[k]),
                name='node %d (t = %.3f s)' % (k, t_nodes[k]), legendgroup='nodes',
                legendgrouptitle_text='poses at nodes' if k == 0 else None,
                showlegend=k in (0, n - 1),
                hovertemplate='node %d, t = %.3f s<br>x = %%{x:.3f} m, z = %%{y:.3f} m'
                              '<extra></extra>' % (k, t_nodes[k])))

    fig.add_trace(go.Scatter(
        x=xmax[:, 0], y=xmax[:, 1], mode='lines',
        line=dict(color=ROOT_COM_COLOR, width=2.5), customdata=t,
        name='root link COM', hovertemplate='t = %{customdata:.3f} s<br>x = %{x:.3f} m, '
                                            'z = %{y:.3f} m<extra>root COM</extra>'))
    if cpts is not None:
        for c, label in enumerate(labels):
            fig.add_trace(go.Scatter(
                x=cpts[:, c, 0], y=cpts[:, c, 1], mode='lines', customdata=t,
                line=dict(color=CONTACT_COLOR, width=2,
                          dash=CONTACT_DASHES[c % len(CONTACT_DASHES)]),
                name='contact %s' % label,
                hovertemplate='t = %%{customdata:.3f} s<br>x = %%{x:.3f} m, z = %%{y:.3f} m'
                              '<extra>%s</extra>' % label))
        impact = sol.impact
        if impact is not None and np.any(impact):
            kk, cc = np.nonzero(np.asarray(impact, dtype=bool))
            ii = node_idx[kk]
            fig.add_trace(go.Scatter(
                x=cpts[ii, cc, 0], y=cpts[ii, cc, 1], mode='markers', name='impacts',
                marker=dict(symbol='x', size=9, color='#d62728'),
                text=['%s at node %d (t = %.3f s)' % (labels[c], k, t_nodes[k])
                      for k, c in zip(kk, cc)],
                hovertemplate='%{text}<extra>impact</extra>'))
    if sol.com is not None:
        fig.add_trace(go.Scatter(
            x=sol.com[:, 0], y=sol.com[:, 1], mode='lines', visible='legendonly',
            line=dict(color='#9467bd', width=1.5, dash='dot'), name='whole-body COM'))

    fig.update_layout(
        title='%s: gait (%d nodes, t_f = %.3f s)' % (_robot(sol), len(t_nodes), t_nodes[-1]),
        template=TEMPLATE, height=560,
        xaxis_title='x [m]', yaxis_title='z [m]')
    fig.update_yaxes(scaleanchor='x', scaleratio=1.0)
    return fig


def _contact_subplots(plan, title_fmt):
    from plotly.subplots import make_subplots

    labels = D.contact_labels(plan)
    rows = max(len(labels), 1)
    fig = make_subplots(rows=rows, cols=1, shared_xaxes=True, vertical_spacing=0.08,
                        specs=[[{'secondary_y': True}]] * rows,
                        subplot_titles=[title_fmt % lab for lab in labels] or None)
    return fig, labels, rows


def contact_forces_figure(plan):
    """Fig. 2b: per contact the normal / tangential contact forces over ``t`` (left axis, N)
    and the impulses as stems at ``t_nodes`` (right axis, N s); sustained contact shaded."""
    import plotly.graph_objects as go

    sol = D.check_plan(plan)
    t, t_nodes = np.asarray(sol.t, dtype=float), np.asarray(sol.t_nodes, dtype=float)
    force = np.asarray(sol.contact_force, dtype=float)
    impulse = sol.contact_impulse
    fig, labels, rows = _contact_subplots(sol, 'contact %s')
    shown = set()
    comp = (('normal', 1, '#1f77b4'), ('tangential', 0, '#d62728'))
    for c, label in enumerate(labels):
        row = c + 1
        first = c == 0
        for name, j, color in comp:
            sym = 'φ<sub>%s</sub>' % name[0]
            fig.add_trace(go.Scatter(
                x=t, y=force[:, c, j], mode='lines', line=dict(color=color, width=2),
                name='%s force %s' % (name, sym), legendgroup='f-' + name, showlegend=first,
                hovertemplate=_hover(sym, 'N', label)),
                row=row, col=1, secondary_y=False)
        if impulse is not None:
            for name, j, color in comp:
                sym = 'Φ<sub>%s</sub>' % name[0]
                xs, ys, sizes = _stems(t_nodes, impulse[:, c, j])
                fig.add_trace(go.Scatter(
                    x=xs, y=ys, mode='lines+markers', line=dict(color=color, width=1.5,
                                                                dash='dot'),
                    marker=dict(size=sizes, symbol='diamond', color=color),
                    name='%s impulse %s' % (name, sym), legendgroup='i-' + name,
                    showlegend=first,
                    hovertemplate=_hover(sym, 'N·s', label)),
                    row=row, col=1, secondary_y=True)
        _shade_contact(fig, sol, c, row, shown)
        fig.update_yaxes(title_text='force [N]', row=row, col=1, secondary_y=False)
        fig.update_yaxes(title_text='impulse [N·s]', row=row, col=1, secondary_y=True,
                         showgrid=False)
    fig.update_xaxes(title_text='t [s]', row=rows, col=1)
    fig.update_layout(title='%s: contact forces and impulses (contact frame)' % _robot(sol),
                      template=TEMPLATE, height=140 + 300 * rows, hovermode='closest')
    return fig


def friction_figure(plan):
    """Fig. 3b: per contact the tangential velocity, the max-dissipation multiplier gamma (left
    axis, m/s) and the friction-cone term mu phi_n - |phi_t| (right axis, N); shaded as Fig. 2b."""
    import plotly.graph_objects as go

    sol = D.check_plan(plan)
    t = np.asarray(sol.t, dtype=float)
    fig, labels, rows = _contact_subplots(sol, 'contact %s')
    shown = set()
    series = (('contact_vt', 'tangential velocity v<sub>t</sub>', 'm/s', '#1f77b4', False),
              ('gamma', 'max-dissipation multiplier γ', 'm/s', '#2ca02c', False),
              ('friction_margin', 'friction cone μφ<sub>n</sub> − |φ<sub>t</sub>|', 'N',
               '#d62728', True))
    for c, label in enumerate(labels):
        row = c + 1
        for key, name, unit, color, right in series:
            values = getattr(sol, key)
            if values is None:
                continue
            fig.add_trace(go.Scatter(
                x=t, y=np.asarray(values[:, c], dtype=float), mode='lines',
                line=dict(color=color, width=2, dash='dash' if right else 'solid'),
                name=name, legendgroup=key, showlegend=c == 0,
                hovertemplate=_hover(name, unit, label)),
                row=row, col=1, secondary_y=right)
        _shade_contact(fig, sol, c, row, shown)
        fig.update_yaxes(title_text='v<sub>t</sub>, γ [m/s]', row=row, col=1,
                         secondary_y=False, zeroline=True)
        fig.update_yaxes(title_text='μφ<sub>n</sub> − |φ<sub>t</sub>| [N]', row=row, col=1,
                         secondary_y=True, showgrid=False)
    fig.update_xaxes(title_text='t [s]', row=rows, col=1)
    fig.update_layout(title='%s: friction (stick / slip)' % _robot(sol), template=TEMPLATE,
                      height=140 + 300 * rows, hovermode='closest')
    return fig


def convergence_figure(history):
    """Fig. 2c: delta, J_px, J_ep over the SCP iterations on a log axis (values <= 0 drawn at a
    floor with an open triangle, the true value in the hover) and the cost on a linear axis;
    when the records name their ``phase`` (``summary.json``'s history), a dashed line where
    the δ_min tail and the refinement begin."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    its, cols = D.history_columns(history)
    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.1,
                        row_heights=[0.62, 0.38],
                        subplot_titles=('tightness δ and penalties (log scale)', 'cost'))
    log_keys = [k for k in ('delta', 'J_px', 'J_ep') if k in cols]
    floor = D.log_floor([cols[k] for k in log_keys])
    names = {'delta': 'δ (tightness)', 'J_px': 'J<sub>px</sub> (virtual-control penalty)',
             'J_ep': 'J<sub>ep</sub> (exact-penalty term)', 'cost': 'cost'}
    colors = {'delta': '#1f77b4', 'J_px': '#ff7f0e', 'J_ep': '#2ca02c', 'cost': '#d62728'}
    for key in log_keys:
        raw = cols[key]
        low = ~(raw > floor)          # zeros, negatives, NaN
        y = np.where(low, floor, raw)
        y[np.isnan(raw)] = np.nan
        fig.add_trace(go.Scatter(
            x=its, y=y, mode='lines+markers', name=names[key], customdata=raw,
            line=dict(color=colors[key], width=2),
            marker=dict(color=colors[key], size=7,
                        symbol=np.where(low, 'triangle-down-open', 'circle').tolist()),
            hovertemplate='iteration %%{x:d}<br>%s = %%{customdata:.4g}<extra></extra>' % key),
            row=1, col=1)
    if 'cost' in cols:
        fig.add_trace(go.Scatter(
            x=its, y=cols['cost'], mode='lines+markers', name=names['cost'],
            line=dict(color=colors['cost'], width=2), marker=dict(size=7),
            hovertemplate='iteration %{x:d}<br>cost = %{y:.6g}<extra></extra>'), row=2, col=1)
    for k, (it, phase) in enumerate(D.phase_starts(history)):
        if k == 0:
            continue               # the first phase starts at the first iteration
        fig.add_vline(x=it - 0.5, line=dict(color='rgba(60, 60, 60, 0.7)', width=1.5,
                                            dash='dash'),
                      annotation_text=D.PHASE_LABELS.get(phase, phase),
                      annotation_position='top right', row='all', col=1)
    fig.update_yaxes(type='log', exponentformat='power', title_text='value (floor %.0e)'
                     % floor, row=1, col=1)
    fig.update_yaxes(title_text='cost [-]', row=2, col=1)
    fig.update_xaxes(title_text='SCP iteration', row=2, col=1, dtick=1 if len(its) <= 20
                     else None)
    title = 'CI-SCvx convergence (%d iterations)' % len(its)
    if not len(its):
        fig.add_annotation(text='no iterations recorded', showarrow=False, xref='paper',
                           yref='paper', x=0.5, y=0.5, font=dict(size=16))
    fig.update_layout(title=title, template=TEMPLATE, height=620)
    return fig


def joint_torques_figure(plan):
    """Joint torques per actuator over ``t`` with the node times as dotted vertical lines."""
    import plotly.colors as pc
    import plotly.graph_objects as go

    sol = D.check_plan(plan)
    t, t_nodes = np.asarray(sol.t, dtype=float), np.asarray(sol.t_nodes, dtype=float)
    tau = np.asarray(sol.tau if sol.tau is not None else np.zeros((t.size, 0)), dtype=float)
    names = [str(n) for n in (sol.actuator_names or ())]
    palette = pc.qualitative.Plotly
    fig = go.Figure()
    for a in range(tau.shape[1]):
        name = names[a] if a < len(names) else 'actuator %d' % a
        fig.add_trace(go.Scatter(
            x=t, y=tau[:, a], mode='lines', name=name,
            line=dict(color=palette[a % len(palette)], width=2),
            hovertemplate='t = %%{x:.3f} s<br>τ = %%{y:.4g} N·m<extra>%s</extra>' % name))
    for k, tk in enumerate(t_nodes):
        fig.add_vline(x=float(tk), line=dict(color='rgba(100, 100, 100, 0.45)', width=1,
                                             dash='dot'),
                      layer='below', name='node', legendgroup='nodes', showlegend=k == 0)
    fig.update_layout(title='%s: joint torques (dotted: node times)' % _robot(sol),
                      template=TEMPLATE, height=480, xaxis_title='t [s]',
                      yaxis_title='torque τ [N·m]', hovermode='x unified')
    return fig


def build_figures(plan, history, intermediate_per_interval=2):
    """All figures of ``plan`` and ``history`` (``IterationRecord`` objects or dicts with
    ``iteration, delta, J_px, J_ep, cost``) as ``{name: plotly Figure}`` keyed by
    :data:`FIGURE_NAMES`, in that order."""
    sol = D.check_plan(plan)
    return {
        'gait': gait_figure(sol, intermediate_per_interval=intermediate_per_interval),
        'contact_forces': contact_forces_figure(sol),
        'friction': friction_figure(sol),
        'convergence': convergence_figure(history),
        'joint_torques': joint_torques_figure(sol),
    }
