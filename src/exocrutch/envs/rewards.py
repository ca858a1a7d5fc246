"""The paper's nine reward terms (§II-E, eqs. 6–18) as pure, unweighted functions over batched arrays.

Every function takes arrays of shape ``(N,)`` (or ``(N, n_act)`` for the action) and returns ``(N,)``; they hold no
state, so one implementation serves the single environment and the batched simulator. The weights live in one
place, ``EnvConfig.scales``; :func:`reward_terms` applies them (eq. 18: ``r = Σ_k scales[k]·r_k``).
"""

from __future__ import annotations

import numpy as np

from exocrutch.envs.config import TERMS  # noqa: F401  (re-exported: the term names, in eq. 18's order)


def r_walk(x_velocity, desired_velocity: float, c_walk: float):
    """Eq. 6: ``exp(-c_walk (ṗ_x − ṗ_x,des)²)``; 1 at the desired speed."""
    return np.exp(-c_walk * (x_velocity - desired_velocity) ** 2)


def r_walk_straight(y_position):
    """Eq. 7: ``−|p_y|``, the lateral distance from the walking line."""
    return -np.abs(y_position)


def r_dont_fall(z_position, z_min: float, z_max: float):
    """Eq. 8 without its size: 1 while ``z_min < p_z < z_max`` (0.65 m, 3.0 m), else 0 (the paper's 5 is the
    scale)."""
    return np.where((z_position > z_min) & (z_position < z_max), 1.0, 0.0)


def r_action(action):
    """The action cost, whose equation the paper omits: ``−Σ a_i²`` of the normalised action a ∈ [−1, 1]ⁿ
    (``F`` scaled by the motors' limits), as in Gymnasium's MuJoCo tasks."""
    return -np.sum(action**2, axis=-1)


def r_orientation(trunk_pitch, target: float):
    """Eq. 9 without its weight: ``−(a_z − 0.35)²``; ``a_z`` is the trunk's forward lean from vertical [rad]."""
    return -((trunk_pitch - target) ** 2)


def foot_flat(trunk_pitch, hip, knee, ankle):
    """Eqs. 11–12: ``(a_z + a_hip + a_knee + a_ankle)²``: the foot's squared pitch (all about parallel axes)."""
    return (trunk_pitch + hip + knee + ankle) ** 2


def r_flat_contact(right_foot_flat, left_foot_flat):
    """Eq. 10 without its weight: ``−(r_foot_flat + l_foot_flat)²``."""
    return -((right_foot_flat + left_foot_flat) ** 2)


def r_crutch_reaction_force(d_right, d_left, exponent: int = 2):
    """Eq. 15 without its weight: ``−(d_r^p + d_l^p)`` of the crutch springs' compressions [m].

    The paper prints eq. 15 with p = 1, but §III compares ``d_r² + d_l²`` and Table V's sizes match p = 2
    (see docs/paper.md); ``exponent`` selects. Extension (negative displacement, an unloaded tip hanging on its
    spring) is not a force on the crutch and counts as zero."""
    d_r, d_l = np.maximum(d_right, 0.0), np.maximum(d_left, 0.0)
    return -(d_r**exponent + d_l**exponent)


def r_hip_angle(hip_flexion_right, hip_flexion_left):
    """Eq. 16 without its size: −1 when both hips are extended behind the trunk (flexion-positive angles < 0);
    the paper's penalty 2 is the scale."""
    return np.where((hip_flexion_right < 0) & (hip_flexion_left < 0), -1.0, 0.0)


def r_ensure_crutch_contact(d_right, d_left, threshold: float):
    """Eq. 17 without its size: −1 when neither crutch spring is compressed by ``threshold`` (3 mm); the
    paper's penalty 2 is the scale."""
    return np.where((d_right < threshold) & (d_left < threshold), -1.0, 0.0)


def r_imitation(imitation_error, sigma: float):
    """Beyond the paper (DeepMimic's pose reward): ``exp(−e/σ²)``, e = mean over the ten joints of
    ``(q − q_ref)²`` [rad²] against the reference gait; 1 on the reference."""
    return np.exp(-imitation_error / sigma**2)


def r_end_effector(end_effector_error, sigma: float):
    """Beyond the paper (DeepMimic's end-effector reward): ``exp(−e/σ²)``, e = mean over the four supports
    (feet, crutch tips) of the squared distance [m²] of their place (forward of the pelvis, height) from the
    reference's: lift the swinging foot, plant the crutch ahead."""
    return np.exp(-end_effector_error / sigma**2)


def r_foot_slip(foot_slip_speed):
    """Beyond the paper (legged_gym's feet-slip penalty): ``−Σ_k |v_xy,k|`` [m/s] over the foot spheres pressed
    onto the floor (load above ``support_load_bw``)."""
    return -foot_slip_speed


def r_swing_clearance(swing_clearance_shortfall):
    """Beyond the paper (legged_gym's and humanoid-gym's swing-height terms): ``−Σ_f max(0, h*·λ_f − h_f)``
    [m] over the feet, h_f the sole's height (its lowest contact sphere), λ_f the reference's lift of that
    foot as a share of its peak (0 in stance, 1 at mid-swing) and h* = ``swing_clearance``."""
    return -swing_clearance_shortfall


def r_support(support_match):
    """Beyond the paper (a periodic contact reward, Siekmann et al.): the share of the four supports (feet,
    crutch tips) that are planted (above ``support_stance_bw``) when the reference gait has them on the ground
    and unloaded (at most ``support_load_bw``) in their swing."""
    return support_match


def r_foot_support(foot_support_match):
    """Beyond the paper: ``r_support``'s share over the two feet only, so that a preset can ask harder for a
    foot loaded through its stance (and unloaded in its swing) without asking the crutches harder too."""
    return foot_support_match


def r_stand_feet(stand_feet_apart):
    """Beyond the paper, for commanded episodes: ``−|x_r − x_l|`` [m], the feet's forward distance (each the mean of
    its contact spheres, as the quiet-standing criterion measures it) while the reference stands, 0 otherwise. The
    end-effector term places each foot relative to the pelvis; this asks the last step of a stop to land beside the
    other foot wherever the pelvis ended (docs/command.md, "Why they stop with the feet apart")."""
    return -np.abs(stand_feet_apart)


def r_action_rate(action_change):
    """Beyond the paper (legged_gym's action-rate penalty): ``−Σ_i (a_i,t − a_i,t−1)²`` of the normalised action the
    motors receive, 0 at an episode's first step being against a zero action. Noisy sensing reaches the motors as
    step-to-step jitter of the action (20–30× the nominal under the suite's noise), which slides loaded feet."""
    return -action_change


def unweighted_terms(quantities: dict, action, cfg) -> dict:
    """Each term of eq. 18 without its weight, from the ``quantities`` (see ``core.Sim.quantities``) and the
    normalised action; ``cfg`` is an ``EnvConfig`` (targets and thresholds)."""
    lo, hi = cfg.healthy_z_range
    d_right, d_left = quantities["crutch_displacement_r"], quantities["crutch_displacement_l"]
    per_weight = 1.0 if cfg.crutch_force_reference_mass is None else \
        cfg.crutch_force_reference_mass / quantities["system_mass"]  # eq. 15 on the share of body weight
    return {
        # eq. 6 against the speed asked at this step (Sim.quantities: the command, docs/command.md)
        "walk": r_walk(quantities["x_velocity"], quantities.get("desired_velocity", cfg.desired_velocity), cfg.c_walk),
        "walk_straight": r_walk_straight(quantities["y_position"]),
        "dont_fall": r_dont_fall(quantities["z_position"], lo, hi),
        "action": r_action(action),
        "orientation": r_orientation(quantities["trunk_pitch"], cfg.orientation_target),
        "flat_contact": r_flat_contact(quantities["foot_flat_r"], quantities["foot_flat_l"]),
        "crutch_reaction_force": r_crutch_reaction_force(d_right * per_weight, d_left * per_weight,
                                                         cfg.crutch_force_exponent),
        "hip_angle": r_hip_angle(quantities["hip_flexion_r"], quantities["hip_flexion_l"]),
        "ensure_crutch_contact": r_ensure_crutch_contact(d_right, d_left, cfg.crutch_contact_threshold),
        "imitation": r_imitation(quantities["imitation_error"], cfg.imitation_sigma),
        "end_effector": r_end_effector(quantities["end_effector_error"], cfg.end_effector_sigma),
        "support": r_support(quantities["support_match"]),
        "foot_slip": r_foot_slip(quantities["foot_slip_speed"]),
        "swing_clearance": r_swing_clearance(quantities["swing_clearance_shortfall"]),
        "foot_support": r_foot_support(quantities["foot_support_match"]),
        # 0 without a command (Sim.quantities always has it; hand-made quantities may not)
        "stand_feet": r_stand_feet(quantities.get("stand_feet_apart", np.zeros_like(quantities["x_velocity"]))),
        "action_rate": r_action_rate(quantities.get("action_change", np.zeros_like(quantities["x_velocity"]))),
    }


def reward_terms(quantities: dict, action, cfg) -> dict:
    """Every term weighted by ``cfg.scales`` (eq. 18: the total reward is the plain sum of the values)."""
    return {k: cfg.scales[k] * v for k, v in unweighted_terms(quantities, action, cfg).items()}
