"""Terminal statuses of the SCP loop."""
from enum import Enum


class ScpStatus(str, Enum):
    """Why the SCP loop stopped (str values are stable for ROS results and logs)."""

    CONVERGED = 'converged'
    MAX_ITERATIONS = 'max_iterations'
    SUBPROBLEM_FAILED = 'subproblem_failed'
    TIME_LIMIT = 'time_limit'
    CANCELED = 'canceled'
    NUMERICAL_ERROR = 'numerical_error'

    def __str__(self):
        return self.value
