# MDOT-Net, paper section 5.2 defaults (Algorithm 3). Changes from the paper are marked CHANGED and
# explained in docs/training.md.
method: mdot
seed: 0
split: configs/split.yaml
out_dir: runs/mdot
threads: 1
beats_per_sample: 2        # a sample is 2 consecutive beats (20 poses); the paper does not say (4 did not fit the budget)
context_beats: 8           # warm-up beats of the causal context before each window
batch_size: 128            # m
epochs: 150                # "convergence occurs around 150 epochs"
optimizer: rmsprop
lr: 0.001
warmup_steps: 100          # CHANGED (added): linear warm-up; plain RMSprop at 1e-3 blew the root translation up in 3 steps
n_gen: 10
eps: 0.01                  # CHANGED meaning: relative to the mean data-data cost (costs are in the hundreds); 0.1 relative let the generator game eq. 8
eps_gw: 0.01               # CHANGED: paper 0.5 on raw costs; here relative to mean-normalised costs
sinkhorn_iters: 30         # L
gw_projections: 20         # M
gw_weight: 1.0
translation_weight: 10.0   # CHANGED (added): c = c_R + 10 c_T; the paper gives no weight
style_cost: 1.0            # CHANGED (added): OT pairs of different styles cost one mean data cost more
cost_method: trace
embed_dim: 32
checkpoint_every: 5
model:
  noise_dim: 16
  local_dim: 128
  context_dim: 128
  latent_dim: 128
  decoder_dim: 256
