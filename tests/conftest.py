"""No MUJOCO_GL default here: the tests render as a user does, with the backend picked when rendering starts
(set MUJOCO_GL to test one backend)."""
