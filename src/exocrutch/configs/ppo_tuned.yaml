# PPO preset that learns on a CPU budget: the paper's algorithm (Tables II-III) with a batched rollout and the
# environment's "tuned" reward preset. Differences from ppo_paper.yaml, each with its reason, in docs/presets.md.
env_id: ExoCrutch-v0
env_kwargs: {preset: tuned, num_threads: 1}
num_envs: 16                # 16 copies x 128 steps = 2048 steps per iteration, as the paper preset
vec_env_fn: exocrutch.envs.vector:from_ppo_config
seed: 0
total_iterations: 1500
num_steps: 128
clip_coef: 0.2
update_epochs: 10
minibatch_size: 256         # 8 minibatches per epoch instead of 32: 4x fewer optimiser steps per iteration
ent_coef: 0.001
ent_coef_decay: 0.99
gae_lambda: 0.95
gamma: 0.99
learning_rate: 0.0003
anneal_lr: false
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
keep_checkpoints: 3
tensorboard: true
progress_bar: true
log_episode_means: [crutch_load_bw, x_velocity]   # per-episode means in progress.csv
