"""``python -m ciscvx_core``: see :mod:`ciscvx_core.cli`."""
import sys

from ciscvx_core.cli import main

sys.exit(main())
