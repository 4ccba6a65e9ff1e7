# The shipped MDOT-Net: exactly the run that made mdot_live/assets/mdot_default.pt (seed 1; its
# epoch-35 checkpoint was picked by `python -m training.evaluation.selection` and exported with --ship).
# `mdot train --config shipped` trains it again. Changes from the paper (configs/train/mdot.yaml) are
# marked CHANGED and explained in docs/training.md; how each was chosen is in docs/experiments.md.
method: mdot
seed: 1
split: configs/split.yaml
out_dir: runs/shipped
threads: 1
beats_per_sample: 2        # a sample is 2 consecutive beats (20 poses); the paper does not say (4 did not fit the budget)
context_beats: 8           # warm-up beats of the causal context before each window
batch_size: 128            # m
epochs: 50                 # CHANGED: the paper converges "around 150 epochs"; 50 with the decay fit the budget
optimizer: rmsprop
lr: 0.001
warmup_steps: 100          # CHANGED (added): linear warm-up; plain RMSprop at 1e-3 blew the root translation up in 3 steps
lr_final: 0.0001           # CHANGED (added): cosine decay from lr to this over the epochs
ema_decay: 0.99            # CHANGED (added): export the EMA of the weights (horizon ~100 generator steps); v2 checkpoints swung in FID from one to the next
n_gen: 10
eps: 0.01                  # CHANGED meaning: relative to the mean data-data cost (costs are in the hundreds); 0.1 relative let the generator game eq. 8
eps_gw: 0.01               # CHANGED: paper 0.5 on raw costs; here relative to mean-normalised costs
sinkhorn_iters: 30         # L
gw_projections: 20         # M
gw_weight: 100.0           # CHANGED: paper eq. (2) adds OT + GW unweighted on raw costs; ours is on mean-normalised costs. 100x (~3 % of OT's gradient): with seed replay, 500x cost FID on three seeds against none (docs/experiments.md)
translation_weight: 10.0   # CHANGED (added): c = c_R + 10 c_T; the paper gives no weight
velocity_weight: 10.0      # CHANGED (added): + 10 c_V, the same cost on frame-to-frame steps (about half the pose cost on data)
style_cost: 1.0            # CHANGED (added): OT pairs of different styles cost one mean data cost more
cost_method: trace
embed_dim: 32
seed_replay: 0.75          # CHANGED (added): share of generated windows started from a generated end pose (training.trainer.Trainer._replay_seeds)
checkpoint_every: 5
model:
  noise_dim: 16
  local_dim: 128
  context_dim: 128
  latent_dim: 128
  decoder_dim: 256
