# Baseline (paper 5.3, Tang et al. 2018 style): the same generator with an LSTM context and no
# noise, regressing the paired ground truth with an L2 loss.
method: lstm_l2
seed: 0
split: configs/split.yaml
out_dir: runs/lstm_l2
threads: 1
beats_per_sample: 2
context_beats: 8
batch_size: 128
epochs: 50                 # as in the results table's runs (the paper's 150 did not fit the budget)
optimizer: rmsprop
lr: 0.001
warmup_steps: 100
checkpoint_every: 10
model:
  context_cell: lstm
  noise_dim: 0
