# Ablation (paper 5.3) with the eighth round's seed replay: configs/train/wgan.yaml (WGAN-GP critics instead of OT
# and GW) at 50 epochs, with three of four generated windows started from a generated end pose, as
# configs/train/mdot_v8_replay.yaml does (docs/training.md "Eighth round").
method: wgan
seed: 0
split: configs/split.yaml
out_dir: runs/wgan_v8_replay
threads: 1
beats_per_sample: 2
context_beats: 8
batch_size: 128
epochs: 50
optimizer: adam
lr: 0.0002
n_critic: 5
gp_weight: 10.0
seed_replay: 0.75
checkpoint_every: 10
model:
  noise_dim: 16
