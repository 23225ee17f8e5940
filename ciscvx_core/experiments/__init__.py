"""Experiments on top of the solver core (ROS-free).

* :mod:`.predictive_sampling` — predictive sampling (Howell et al. 2022, the algorithm of MuJoCo
  MPC) on ``mujoco.rollout``: spline policy, sampler, plan reference and the LQR-style tracking
  policy (:class:`~.predictive_sampling.PlanTracker`), reusable by the tracker node.
* :mod:`.cheetah_env` — Gymnasium HalfCheetah-v5 helpers: planning model, the baseline reward
  (env reward + gait phasing + discards), closed-loop runs and scoring with the real env.
* :mod:`.half_cheetah` — ``python -m ciscvx_core.experiments.half_cheetah --out DIR``
  (paper Sec. VI-C).
"""
