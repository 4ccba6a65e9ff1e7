# Ablation (paper 5.3): OT and GW replaced by WGAN-GP critics (skeleton-graph conv critic of dances,
# critic of music-dance pairs). Adam (0.5, 0.9) as usual for WGAN-GP; 5 critic steps per generator step.
method: wgan
seed: 0
split: configs/split.yaml
out_dir: runs/wgan
threads: 1
beats_per_sample: 2
context_beats: 8
batch_size: 128
epochs: 50                 # as in the results table's runs (the paper's 150 did not fit the budget)
optimizer: adam
lr: 0.0002
n_critic: 5
gp_weight: 10.0
checkpoint_every: 10
model:
  noise_dim: 16
