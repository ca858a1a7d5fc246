"""exocrutch: RL walking controllers for a lower-limb exoskeleton user on forearm crutches."""

import os as _os

# Headless rendering by default (MuJoCo reads this when it is first imported); set MUJOCO_GL=glfw for a window.
_os.environ.setdefault("MUJOCO_GL", "egl")
if _os.environ["MUJOCO_GL"] in ("egl", "osmesa"):
    _os.environ.setdefault("PYOPENGL_PLATFORM", _os.environ["MUJOCO_GL"])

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
