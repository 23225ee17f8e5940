"""``python -m ciscvx_ros.tracker [--ros-args ...]``."""
import sys

from . import main

sys.exit(main())
