"""The ragdoll's world on the Blender side: balance, drag, colliders and feet settings, their
reading, and the World and Collider panels."""
