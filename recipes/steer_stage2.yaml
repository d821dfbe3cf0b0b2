# scripts/train_default_policies.sh, the STEER policy.
# Stage 2: continued (--init the stage-1 checkpoint) on the data with each side grasp's side named, every
# close extended back over the frames already at the closing pose (close_radius); closing at p > 0.6.
# The script passes --dataset, --out and --init; every other option is set here.

labels: dense
steps: 4000
lr: 0.0003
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
close_radius: 0.012
close_threshold: 0.6
midline_y: 0.0
side_code: 1.0
name_match: 0.0
threads: 2
reduce_threads: 1
