"""``python -m ciscvx_ros.planner [--ros-args ...]``."""
import sys

from . import main

sys.exit(main())
