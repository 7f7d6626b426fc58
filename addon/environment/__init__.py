"""The environment on the Blender side: the scene's collider meshes (the Ragdoll Collider
toggle every mesh has, its panel) read into the physics world's colliders and terrain."""
