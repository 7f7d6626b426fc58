"""``python -m active_ragdoll``: the command line (see addon/cli/)."""

import sys

from .addon.cli.main import main

sys.exit(main())
