"""Task files in, solution files out (the contracts other tools read)."""
from .tasks import load_task_file, task_from_dict  # noqa: F401
from .outputs import solution_arrays, summary_dict, write_outputs  # noqa: F401
