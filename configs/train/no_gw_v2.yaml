# Ablation (paper 5.3) of configs/train/mdot_v2.yaml: the same run without the Gromov-Wasserstein term.
method: mdot
seed: 0
split: configs/split.yaml
out_dir: runs/no_gw_v2
threads: 1
beats_per_sample: 2
context_beats: 8
batch_size: 128
epochs: 50
optimizer: rmsprop
lr: 0.001
warmup_steps: 100
lr_final: 0.0001
n_gen: 10
eps: 0.01
sinkhorn_iters: 30
gw_weight: 0.0
translation_weight: 10.0
velocity_weight: 10.0
style_cost: 1.0
checkpoint_every: 5
model:
  noise_dim: 16
