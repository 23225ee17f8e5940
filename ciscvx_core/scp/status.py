"""Deprecated: the SCP loop's statuses are :class:`ciscvx_core.outcome.Outcome` members (its
``SCP_OUTCOMES``). ``ScpStatus`` stays an alias only until ``pipeline._refine`` is moved onto
``Outcome``."""
from ..outcome import Outcome

ScpStatus = Outcome
