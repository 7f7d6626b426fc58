"""The thrown ball on the Blender side: its settings, reading and showing, panel and operator."""
