"""The motion-capture corpus: DeepMimic's clips as Blender scenes, baked and reported."""
