"""Write docs/SETTINGS.md from the settings tables in physics/ (``make docs``)."""

import os
import sys

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.dirname(REPO))

from active_ragdoll.physics.setting_tables import settings_markdown  # noqa: E402

if __name__ == "__main__":
    with open(os.path.join(REPO, "docs", "SETTINGS.md"), "w", encoding="utf-8") as stream:
        stream.write(settings_markdown())
