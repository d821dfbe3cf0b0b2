# scripts/train_default_policies.sh, the STEER policy.
# Stage 3: continued (--init the stage-2 checkpoint) with the object names made to matter: made-up names
# (name_swap), the pointer taught its target (pointer_loss), the encoder's name similarity (name_match).
# Two threads with their own LayerNorm sums (reduce_threads 0): the shipped weights were trained so.
# The script passes --dataset, --out and --init; every other option is set here.

labels: dense
steps: 3000
lr: 0.0002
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
name_swap: 0.5
pointer_loss: 1.0
close_radius: 0.012
close_threshold: 0.6
midline_y: 0.0
side_code: 1.0
name_match: 10.0
threads: 2
reduce_threads: 0
