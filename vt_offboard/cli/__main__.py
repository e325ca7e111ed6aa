"""``python -m vt_offboard.cli``: :func:`vt_offboard.cli.main` (its own stop handlers)."""

import sys

from vt_offboard.cli import main

sys.exit(main())
