"""``python -m ciscvx_core track-bench --json FILE``: each shipped task solved (or loaded with
``--plans DIR``) and tracked in MuJoCo with each mode (see :mod:`.track_command`)."""
from .track_command import bench_arguments as add_arguments  # noqa: F401
from .track_command import run_bench as run  # noqa: F401
