# scripts/train_default_policies.sh, the STEER policy.
# Stage 1: from scratch on the 1440 demonstrations of the 8 default tasks and the 120 bowl and block picks.
# LayerNorm's backward on one thread (reduce_threads 1): the weights of the one-thread run that shipped.
# The script passes --dataset, --out and --init; every other option is set here.

labels: dense
steps: 10000
lr: 0.001
warmup: 100
weight_decay: 0.0001
batch_size: 128
seed: 2
balance: 0.5
val_fraction: 0.15
eval_every: 1000
val_samples: 5000
save_every: 500
name_augment: 0.3
side_augment: 0.5
name_swap: 0.0
pointer_loss: 0.0
close_radius: 0.0
close_threshold: 0.05
midline_y: 0.0
side_code: 0.0
name_match: 0.0
threads: 2
reduce_threads: 1
