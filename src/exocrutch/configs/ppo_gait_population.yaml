# PPO preset for one controller for many users (issue 29, docs/users.md): ppo_gait_frontal.yaml on the environment's
# "gait_population" preset (a training user of the "clinic" population per episode, its stature and mass observed).
# Each process first builds the 15 users' models and reference gaits (about 2 minutes).
# Since 23 Dec 2026 the training simulates at a 1 ms MuJoCo step (100 Hz control kept), 1000 iterations: the 2 ms
# step's soft contacts let loaded feet slide, and from scratch at 1 ms the baselines walk on 5 and 3 of the 5
# held-out users in every episode where 2 ms gave 2 and 3 (docs/users.md, "Trained from scratch at 1 ms"). Before:
# 500 iterations at 2 ms (add --set total_iterations=500 --set env_kwargs.physics_timestep=null
# --set env_kwargs.frame_skip=5 to repeat the 20-22 Dec runs).
env_id: ExoCrutch-v0
env_kwargs: {preset: gait_population, num_threads: 1, physics_timestep: 0.001, frame_skip: 10}
num_envs: 16                # 16 copies x 128 steps = 2048 steps per iteration, as the paper preset
vec_env_fn: exocrutch.envs.vector:from_ppo_config
seed: 0
total_iterations: 1000       # 2.05 M steps, about 74 min beside three other runs on 2 cores
num_steps: 128
clip_coef: 0.2
update_epochs: 10
minibatch_size: 256         # 8 minibatches per epoch instead of 32: 4x fewer optimiser steps per iteration
ent_coef: 0.001
ent_coef_decay: 0.99
gae_lambda: 0.95
gamma: 0.99
learning_rate: 0.0003
anneal_lr: true             # v9: linear decay to 0 over the iterations; v7 drifted late (docs/history.md)
adam_eps: 1.0e-05
vf_coef: 0.5
clip_vloss: false
vf_clip_coef: 0.2
max_grad_norm: 0.5
norm_adv: true
norm_obs: true
clip_obs: 10.0
norm_reward: true
clip_reward: 10.0
hidden_sizes: [200]
input_activation: tanh
min_std: 0.001
init_std: 0.5               # torque noise of +-50% of the motor limits at 100 Hz only shakes the body
update_impl: fused
torch_threads: 1
checkpoint_every: 50
keep_checkpoints: 100       # all of them, for `exocrutch select` (~1 MB each)
validation_episodes: 10     # `exocrutch select` checks each checkpoint on 10 episodes instead of 5
selection_rule: steadiest   # ties: the checkpoint whose neighbours pass the most (docs/gait_analysis.md, "Choosing the policy")
select_after_training: true  # `exocrutch sweep` then runs `exocrutch select` on each run
tensorboard: true
progress_bar: true
log_episode_means: [crutch_load_bw, x_velocity]   # per-episode means in progress.csv
