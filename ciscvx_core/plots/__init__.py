"""Plotly figures of a CI-SCvx plan (the paper's Figs. 2-3): gait, contact forces and
impulses, friction / stick-slip, SCP convergence and joint torques. They read a
:class:`~ciscvx_core.plan.Plan` and the SCP history.

plotly is imported lazily inside the figure builders, so importing this package is cheap.

    from ciscvx_core.plots import load_solution, write_figures
    write_figures('out/', load_solution('solution.npz'), history)
"""
from .export import load_history, load_solution, write_figures
from .figures import (FIGURE_NAMES, build_figures, contact_forces_figure, convergence_figure,
                      friction_figure, gait_figure, joint_torques_figure)

__all__ = ['FIGURE_NAMES', 'build_figures', 'contact_forces_figure', 'convergence_figure',
           'friction_figure', 'gait_figure', 'joint_torques_figure', 'load_history',
           'load_solution', 'write_figures']
