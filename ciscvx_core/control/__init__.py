"""The control stage (ROS-free): a plan in, a MuJoCo replay of it out.

A :class:`~ciscvx_core.plan.Plan` (from ``pipeline.solve``, or read back from a ``Plan`` message by
``ciscvx_ros``) is replayed in MuJoCo by :class:`~.replay.ReplaySim` with one of three
controllers (``MODES``): feed-forward of the planned controls, joint-space PD on the planned
states, or closed-loop predictive sampling (:class:`~.predictive_sampling.PlanTracker`). Every
controller reads the plan through :meth:`Plan.at <ciscvx_core.plan.Plan.at>`, the one
interpolation of a plan. :class:`~.render.FrameRecorder` renders a replay headless.

* :mod:`.replay` — ``ReplaySim(model, plan, mode, kp, kd, sampler)``, ``resolve_mjcf``,
  ``ReplayError`` (a plan that does not fit the MJCF);
* :mod:`.predictive_sampling` — predictive sampling (Howell et al. 2022, the MJPC algorithm) on
  ``mujoco.rollout``: spline policy, sampler, the tracking objective and ``PlanTracker``; also
  used by ``experiments.half_cheetah``;
* :mod:`.render` — ``FrameRecorder`` (PNG frames and a GIF/MP4).

The ``tracker`` node (``ciscvx_ros.tracker``) is the ROS adapter of this stage.
"""
from .predictive_sampling import PlanTracker, SamplerConfig  # noqa: F401
from .render import FrameRecorder  # noqa: F401
from .replay import MODES, ReplayError, ReplaySim, resolve_mjcf  # noqa: F401
