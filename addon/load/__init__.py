"""The carried load on the Blender side: its settings, reading and keying, panel and operator."""
