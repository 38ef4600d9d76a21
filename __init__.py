"""Visibility Skeleton: a Blender extension computing the 3-D visibility complex of a scene.

The repository root is the extension package ``visibility_skeleton`` (installed by Blender as
``bl_ext.<repo>.visibility_skeleton``). ``core/`` is the Blender-independent geometry, ``addon/``
the Blender glue; this file only hands Blender the glue's register/unregister.
"""

from .addon import register, unregister
