# scripts/train_default_policies.sh, the RT-1-style baseline (the episodes' coarse tasks).
# Stage 4 (a candidate, not shipped): continued (--init the stage-3 checkpoint) on the "move X over Y" demonstrations and more of the
# default tasks, with the STEER policy's stage-4 options (recipes/steer_stage4.yaml).
# The script passes --dataset, --out and --init; every other option is set here.

labels: original
steps: 2000
lr: 0.0001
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
side_code: 0.0
name_match: 10.0
threads: 2
reduce_threads: 0
