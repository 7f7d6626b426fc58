"""Write the ragdoll's MuJoCo model as MJCF XML (the export operator and the CLI use it)."""

import os

from ..physics import RagdollError
from .safe_output import OutputFiles
from .session import build_sessions


def export_mjcf(sources, scene, filepath):
    """Write the MuJoCo model of the armatures ``sources`` (one world) to ``filepath``;
    returns the path written."""
    xml = build_sessions(list(sources), scene)[0].ragdoll.to_xml()
    folder = os.path.dirname(os.path.abspath(filepath))
    if not os.path.isdir(folder):
        raise RagdollError(f"Cannot write '{filepath}': the folder '{folder}' does not exist")

    def write(path):
        with open(path, "w", encoding="utf-8") as stream:
            stream.write(xml)
    with OutputFiles([filepath], "MJCF export") as files:
        files.write(filepath, write)
        files.commit()
    return filepath
