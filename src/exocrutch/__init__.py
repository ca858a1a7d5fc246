"""exocrutch: RL walking controllers for a lower-limb exoskeleton user on forearm crutches.

Importing it registers ``ExoCrutch-v0`` with Gymnasium and leaves ``MUJOCO_GL`` alone: the OpenGL backend is
picked when rendering starts (``exocrutch.render``).
"""

__version__ = "0.1.0"


def _register() -> None:
    import gymnasium

    if "ExoCrutch-v0" not in gymnasium.registry:
        gymnasium.register("ExoCrutch-v0", entry_point="exocrutch.envs.exo_env:ExoCrutchEnv",
                           vector_entry_point="exocrutch.envs.vector:ExoCrutchVectorEnv", max_episode_steps=2000)


_register()
