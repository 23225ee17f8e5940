"""The control stage (ROS-free): a plan in, a MuJoCo replay of it out.

A :class:`~ciscvx_core.plan.Plan` (from ``pipeline.solve``, or read back from a ``Plan`` message by
``ciscvx_ros``) is replayed in MuJoCo, on the plan's terrain, by :class:`~.replay.ReplaySim` with
one of five controllers (``MODES``): ``mpc`` (the default; receding-horizon iLQR on MuJoCo's own
dynamics, :class:`~.ilqr.ILQRTracker`), ``tvlqr`` (TVLQR on the plan, the cheap baseline),
feed-forward of the planned controls, joint-space PD on the planned states, or closed-loop
predictive sampling (:class:`~.predictive_sampling.PlanTracker`). Every controller reads the plan
through :meth:`Plan.at <ciscvx_core.plan.Plan.at>`, the one interpolation of a plan.
:class:`~.render.FrameRecorder` renders a replay headless.

* :mod:`.replay` — ``ReplaySim(model, plan, mode, kp, kd, sampler, mpc, cost)``,
  ``resolve_mjcf``, ``ReplayError`` (a plan that does not fit the MJCF or its terrain);
* :mod:`.ilqr` — ``ILQRTracker``, ``MPCConfig``: model-predictive tracking by iLQR;
* :mod:`.tvlqr` — ``riccati``, ``TVLQRTracker``, ``TrackingCost``, ``default_cost``;
* :mod:`.derivatives` — MuJoCo's one-step derivatives (``mjd_transitionFD``), one-sided at
  contact onset;
* :mod:`.terrain` — ``model_for_plan``, ``replay_model``: the plan's terrain (a sinusoid height
  field) in the MuJoCo model, ``check_terrain``;
* :mod:`.track_command`, :mod:`.track_bench` — the ``track`` and ``track-bench`` commands
  (``track_plan``: one replay to its row of errors and torque costs);
* :mod:`.predictive_sampling` — predictive sampling (Howell et al. 2022, the MJPC algorithm) on
  ``mujoco.rollout``: spline policy, sampler, the tracking objective and ``PlanTracker``; also
  used by ``experiments.half_cheetah``;
* :mod:`.render` — ``FrameRecorder`` (PNG frames and a GIF/MP4).

The ``tracker`` node (``ciscvx_ros.tracker``) is the ROS adapter of this stage.
"""
from .predictive_sampling import PlanTracker, SamplerConfig  # noqa: F401
from .render import FrameRecorder  # noqa: F401
from .replay import DEFAULT_MODE, MODES, ReplayError, ReplaySim, resolve_mjcf  # noqa: F401
