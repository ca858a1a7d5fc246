"""exocrutch: RL walking controllers for a lower-limb exoskeleton user on forearm crutches.

Importing it registers ``ExoCrutch-v0`` with Gymnasium and leaves ``MUJOCO_GL`` alone: the OpenGL backend is
picked when rendering starts (``exocrutch.render``).
"""

__version__ = "0.1.0"

# §III's evaluation protocol, one home each:
#: ExoCrutch-v0's time limit [control steps]; §III evaluates every agent over 2000 time steps
EPISODE_STEPS = 2000
#: §III: every agent's crutch cost (Table V) is eq. 15 with this weight, whatever weight it was trained with
EVALUATION_CRUTCH_WEIGHT = 4.0e4


def _register() -> None:
    import gymnasium

    if "ExoCrutch-v0" not in gymnasium.registry:
        gymnasium.register("ExoCrutch-v0", entry_point="exocrutch.envs.exo_env:ExoCrutchEnv",
                           vector_entry_point="exocrutch.envs.vector:ExoCrutchVectorEnv",
                           max_episode_steps=EPISODE_STEPS)


_register()
