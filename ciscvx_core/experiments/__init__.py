"""Experiments on top of the solver core (ROS-free).

Predictive sampling (Howell et al. 2022) lives in :mod:`ciscvx_core.control.predictive_sampling`
(the tracker's controller too); the study uses it from there.

* :mod:`.cheetah_env` — Gymnasium HalfCheetah-v5 helpers: planning model, the baseline reward
  (env reward + gait phasing + discards), closed-loop runs and scoring with the real env.
* :mod:`.half_cheetah` — ``python -m ciscvx_core.experiments.half_cheetah --out DIR``
  (paper Sec. VI-C).
"""
