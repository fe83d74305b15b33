"""``python -m rlseg_core.cli``: the ``rlseg`` command."""

import sys

from rlseg_core.cli import main

sys.exit(main())
