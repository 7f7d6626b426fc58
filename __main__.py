"""``python -m active_ragdoll``: the command line (see addon/cli/)."""

import sys

from . import register, unregister
from .addon.cli.main import main

sys.exit(main(register=register, unregister=unregister))
