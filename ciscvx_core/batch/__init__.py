"""Gait libraries: a grid of goals solved on Ray (``python -m ciscvx_core batch``).

- :mod:`.grid`: grid files (a base task file, ``mode: product | zip``, dotted keys to vary)
  → :class:`~.grid.Grid` of :class:`~.grid.GoalSpec`;
- :mod:`.runner`: the Ray driver (:func:`~.runner.run_batch`, one actor per worker) and the
  worker side (:func:`~.runner.solve_goal`);
- :mod:`.index`: ``DIR/index.json``, written atomically after every goal, and the goal folders;
- :mod:`.page`: ``DIR/library.html``.

Importing this package imports neither Ray nor JAX.
"""
from .grid import Grid, GoalSpec, GridError, load_grid, parse_grid
from .index import INDEX_NAME, LibraryError, read_index

__all__ = ['GoalSpec', 'Grid', 'GridError', 'INDEX_NAME', 'LibraryError', 'load_grid',
           'parse_grid', 'read_index']
