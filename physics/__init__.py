"""The physics core: skeleton -> MuJoCo ragdoll -> tracked motion. numpy + mujoco only.

Nothing here imports bpy: the Blender side fills in a Skeleton and target transforms, and
reads body transforms back.
"""

from .config import SETTINGS, RagdollConfig
from .errors import RagdollError
from .layout import BodyLayout, plan_bodies
from .model_builder import CharacterSpec, RagdollModel, WorldModel, build_model, build_world
from .simulation import Simulation, TargetPose, simulate_world, target_from_world
from .world import World
from .skeleton import Skeleton

__all__ = ["SETTINGS", "BodyLayout", "CharacterSpec", "RagdollConfig", "RagdollError",
           "RagdollModel", "Simulation", "Skeleton", "TargetPose", "World", "WorldModel",
           "build_model", "build_world", "plan_bodies", "simulate_world", "target_from_world"]
