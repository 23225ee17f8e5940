"""Write the solution figures as standalone HTML files (plotly.js embedded, works offline)."""
import json
import os

from .figures import build_figures


def write_figures(out_dir, plan, history, intermediate_per_interval=2):
    """Write ``<name>.html`` for every figure of :func:`build_figures` of ``plan`` (a
    :class:`~ciscvx_core.plan.Plan`) and ``history`` into ``out_dir``.

    Each file embeds plotly.js (``include_plotlyjs=True``, about 4.7 MB) so it opens without a
    network connection. Returns the paths written, in :data:`FIGURE_NAMES` order.
    """
    figures = build_figures(plan, history,
                            intermediate_per_interval=intermediate_per_interval)
    out_dir = os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    paths = []
    for name, fig in figures.items():
        path = os.path.join(out_dir, name + '.html')
        fig.write_html(path, include_plotlyjs=True, full_html=True,
                       config={'displaylogo': False, 'responsive': True})
        paths.append(path)
    return paths


def load_solution(path):
    """The :class:`~ciscvx_core.plan.Plan` of a ``solution.npz`` (``io.outputs.read_npz``)."""
    from ..io.outputs import read_npz
    return read_npz(path)


def load_history(path):
    """History records from a JSON file: a list of dicts, or a dict with a ``history`` list."""
    with open(os.fspath(path)) as f:
        data = json.load(f)
    if isinstance(data, dict):
        data = data.get('history', [])
    return list(data)
