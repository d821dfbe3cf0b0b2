"""A small SAC learner with RLPD/DroQ choices, for CPU-sized locomotion (ROAM's base learner).

- :mod:`steer.rl.networks`: a critic *ensemble* whose members are stacked weight tensors evaluated in one
  batched matmul (``torch.baddbmm``), LayerNorm and optional dropout per member; a tanh-Gaussian actor.
- :mod:`steer.rl.sac`: :class:`~steer.rl.sac.SAC` (:class:`~steer.rl.sac.SACConfig`): min over a random
  subset of the ensemble for the target, mean of the ensemble for the actor, learned temperature, an
  update-to-data ratio, and symmetric sampling (half prior, half online) through
  :func:`~steer.rl.buffer.sample_symmetric`.
- :mod:`steer.rl.buffer`: a numpy ring :class:`~steer.rl.buffer.ReplayBuffer` with state save/load.
- :mod:`steer.rl.checkpoint`: safetensors + JSON checkpoints written atomically (temp file + ``os.replace``).
- :mod:`steer.rl.loop`: an online training loop with periodic checkpoints and bit-for-bit resume.

Importing this package does not import torch; the submodules do.
"""
