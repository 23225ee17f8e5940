"""Task files in, solution files out (the contracts other tools read)."""
from .tasks import load_task_file, task_from_dict  # noqa: F401
from .outputs import (npz_arrays, read_npz, summary_dict,  # noqa: F401
                      write_npz, write_outputs)
