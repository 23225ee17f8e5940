"""ciscvx_core: the ROS-free CI-SCvx solver core (JAX + NumPy + Clarabel).

Importing it configures JAX once for the whole process: float64 on, the XLA CPU scheduler flag
that avoids a deadlock of vmapped RK loops on small machines, and a persistent compilation cache
outside the repository (``$CISCVX_CACHE_DIR`` or ``~/.cache/ciscvx_ros/jax``).
"""
import os

_XLA_FLAG = '--xla_cpu_enable_concurrency_optimized_scheduler=false'
if _XLA_FLAG not in os.environ.get('XLA_FLAGS', ''):
    os.environ['XLA_FLAGS'] = (os.environ.get('XLA_FLAGS', '') + ' ' + _XLA_FLAG).strip()

import jax  # noqa: E402  (the flag above must be set before the XLA backend starts)

jax.config.update('jax_enable_x64', True)
CACHE_DIR = os.environ.get(
    'CISCVX_CACHE_DIR', os.path.join(os.path.expanduser('~'), '.cache', 'ciscvx_ros', 'jax'))
jax.config.update('jax_compilation_cache_dir', CACHE_DIR)
jax.config.update('jax_persistent_cache_min_compile_time_secs', 0.5)

__version__ = '0.1.0'
