"""``DIR/library.html``: the library at a glance (Plotly, plotly.js embedded: opens offline).

One column per varied grid parameter, one row per figure of merit (SCP iterations, solve time,
torque cost ∫ Σ τ² dt): a point per goal, valid goals as dots, failed goals as red crosses (at
the value of their best iterate, or on the axis when nothing was solved). Clicking a point opens
that goal's gait figure (``goals/<id>/gait.html``). Below, a table of every row with links.
"""
import html
import json
import os

from .index import atomic_write, read_index

PAGE_NAME = 'library.html'
METRICS = (('iterations', 'SCP iterations'), ('solve_time_s', 'solve time (s)'),
           ('torque_cost', 'torque cost (N²m²s)'))
VALID_COLOR = '#1f77b4'
FAILED_COLOR = '#d62728'

CLICK_JS = """
var plot = document.getElementById('{plot_id}');
plot.on('plotly_click', function (data) {
  var url = data.points.length ? data.points[0].customdata : null;
  if (url) { window.open(url, '_blank'); }
});
"""


def _keys(index):
    grid = index.get('grid') or {}
    keys = list(grid.get('keys') or [])
    for row in index['goals']:
        for k in row.get('params', {}):
            if k not in keys:
                keys.append(k)
    return keys or ['goal']


def _hover(row):
    params = '<br>'.join(f'{html.escape(str(k))} = {html.escape(str(v))}'
                         for k, v in row.get('params', {}).items())
    msg = html.escape(str(row.get('message') or ''))[:120]
    return (f'<b>{html.escape(row["id"])}</b><br>{params}<br>status: {row.get("status")}'
            + ('' if row.get('valid') else f'<br>{msg}')
            + ('<br>(click: gait figure)' if row.get('figure') else ''))


def library_figure(index):
    """The Plotly figure of ``index`` (an ``index.json`` mapping)."""
    from plotly.subplots import make_subplots
    import plotly.graph_objects as go
    keys = _keys(index)
    rows = index['goals']
    fig = make_subplots(rows=len(METRICS), cols=len(keys), shared_xaxes='columns',
                        shared_yaxes='rows', vertical_spacing=0.06, horizontal_spacing=0.04,
                        column_titles=keys, row_titles=[t for _, t in METRICS])
    for r, (metric, title) in enumerate(METRICS, start=1):
        for c, key in enumerate(keys, start=1):
            for valid in (True, False):
                sel = [row for row in rows if bool(row.get('valid')) is valid]
                if not sel:
                    continue
                fig.add_trace(go.Scatter(
                    x=[row.get('params', {}).get(key) for row in sel],
                    y=[row.get(metric) if row.get(metric) is not None else 0 for row in sel],
                    mode='markers', name='valid' if valid else 'failed',
                    legendgroup='valid' if valid else 'failed',
                    showlegend=(r == 1 and c == 1),
                    marker=dict(color=VALID_COLOR if valid else FAILED_COLOR,
                                symbol='circle' if valid else 'x', size=9 if valid else 11),
                    customdata=[row.get('figure') for row in sel],
                    hovertext=[_hover(row) for row in sel], hoverinfo='text'),
                    row=r, col=c)
            if c == 1:
                fig.update_yaxes(title_text=title, row=r, col=c)
            if r == len(METRICS):
                fig.update_xaxes(title_text=key, row=r, col=c)
    n_valid = sum(1 for row in rows if row.get('valid'))
    name = (index.get('grid') or {}).get('name') or 'library'
    fig.update_layout(title=f'{name}: {len(rows)} goals, {n_valid} valid, '
                            f'{len(rows) - n_valid} failed (click a point: its gait figure)',
                      height=260 * len(METRICS) + 120, width=max(700, 420 * len(keys)),
                      hovermode='closest', template='plotly_white')
    return fig


def _table(index):
    keys = _keys(index)
    head = ''.join(f'<th>{html.escape(k)}</th>' for k in
                   ['id'] + keys + ['status', 'iterations', 'solve s', 'torque', 'files'])
    body = []
    for row in index['goals']:
        fmt = (lambda v, f: '' if v is None else format(v, f))
        links = ' '.join(f'<a href="{html.escape(row[k])}">{label}</a>'
                         for k, label in (('figure', 'gait'), ('summary', 'summary'),
                                          ('solution', 'npz')) if row.get(k))
        cells = ([html.escape(row['id'])]
                 + [html.escape(json.dumps(row.get('params', {}).get(k))) for k in keys]
                 + [html.escape(str(row.get('status'))), fmt(row.get('iterations'), 'd'),
                    fmt(row.get('solve_time_s'), '.1f'), fmt(row.get('torque_cost'), '.4g'),
                    links])
        style = '' if row.get('valid') else f' style="color:{FAILED_COLOR}"'
        title = html.escape(str(row.get('message') or ''), quote=True)
        body.append(f'<tr{style} title="{title}">' + ''.join(f'<td>{c}</td>' for c in cells)
                    + '</tr>')
    return f'<table><thead><tr>{head}</tr></thead><tbody>{"".join(body)}</tbody></table>'


def page_html(index):
    """The whole ``library.html`` of ``index`` as text."""
    import plotly.io as pio
    fig = library_figure(index)
    div = pio.to_html(fig, include_plotlyjs=True, full_html=False, post_script=CLICK_JS,
                      config={'displaylogo': False, 'responsive': True})
    name = html.escape((index.get('grid') or {}).get('name') or 'library')
    return ('<!DOCTYPE html>\n<html><head><meta charset="utf-8">'
            f'<title>{name}</title><style>body{{font-family:sans-serif;margin:1em}}'
            'table{border-collapse:collapse;font-size:13px}'
            'td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}</style></head>'
            f'<body>{div}<h3>Goals</h3>{_table(index)}</body></html>\n')


def write_page(out_dir):
    """Write ``library.html`` of library folder ``out_dir`` from its ``index.json``; returns
    its path."""
    path = os.path.join(os.fspath(out_dir), PAGE_NAME)
    atomic_write(path, page_html(read_index(out_dir)).encode())
    return path
