# Ablation (paper 5.3): MDOT-Net without the Gromov-Wasserstein term.
method: mdot
seed: 0
split: configs/split.yaml
out_dir: runs/no_gw
threads: 1
beats_per_sample: 2
context_beats: 8
batch_size: 128
epochs: 150
optimizer: rmsprop
lr: 0.001
warmup_steps: 100
n_gen: 10
eps: 0.01
sinkhorn_iters: 30
gw_weight: 0.0
translation_weight: 10.0
style_cost: 1.0
checkpoint_every: 10
model:
  noise_dim: 16
