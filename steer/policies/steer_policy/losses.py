"""The training loss of the STEER policy and its validation metrics."""

from __future__ import annotations

from typing import Any

import numpy as np

from steer.policies.steer_policy.configuration_steer_policy import SteerPolicyConfig
from steer.policies.steer_policy.data import TrainingData


class TrainingTensors:
    """The training data as torch tensors, plus the per-sample targets (``instr_emb``: every text's
    embedding, the rows that instruction indices point at)."""

    def __init__(self, data: TrainingData, policy: SteerPolicyConfig, instr_emb: np.ndarray):
        import torch

        from steer.policies.steer_policy.modeling_steer_policy import actions_to_bins

        self.robot = torch.from_numpy(data.robot)
        self.objects = torch.from_numpy(data.objects)
        self.bins = torch.from_numpy(actions_to_bins(data.actions, policy))
        self.gripper = torch.from_numpy((data.actions[:, 6] > policy.gripper_threshold).astype(np.int64))
        self.frame = torch.from_numpy(data.sample_frame)
        self.instr = torch.from_numpy(data.sample_instr)
        self.done = torch.from_numpy(data.sample_done)
        self.act = torch.from_numpy(data.sample_act)
        self.instr_emb = torch.from_numpy(instr_emb)


def compute_loss(
    model: Any,
    t: TrainingTensors,
    names: Any,
    idx: Any,
    instr: Any = None,
    pointer_target: Any = None,
    pointer_weight: float = 0.0,
    details: bool = True,
) -> tuple[Any, dict[str, float]]:
    """Loss of samples ``idx``: arm-bin cross-entropy (mean over the 6 dimensions) + gripper cross-entropy
    (action samples only) + termination BCE.

    ``instr`` overrides the samples' text rows (augmentation); default: their own instructions.
    ``pointer_target`` ``(B,)`` (the object each sample's instruction aims at, -1 for none) adds
    ``pointer_weight`` x the cross-entropy of the target pointer against it. With ``details=False`` the
    metrics hold the loss alone (all the training loop records; the rest cost about 0.4 ms a step).

    Returns:
        ``(loss tensor, metrics)`` with ``loss``, ``arm``, ``gripper``, ``done`` and accuracies.
    """
    import torch
    import torch.nn.functional as F

    fr = t.frame[idx]
    instr = t.instr[idx] if instr is None else instr
    out = model(t.robot[fr], t.objects[fr], names, t.instr_emb[instr])
    act = t.act[idx]
    n_act = act.sum().clamp_min(1)
    arm_ce = F.cross_entropy(out["arm"].transpose(1, 2), t.bins[fr], reduction="none").mean(1)
    grip_ce = F.cross_entropy(out["gripper"], t.gripper[fr], reduction="none")
    arm = (arm_ce * act).sum() / n_act
    grip = (grip_ce * act).sum() / n_act
    done = F.binary_cross_entropy_with_logits(out["done"], t.done[idx])
    loss = arm + grip + done
    pointer = None
    if pointer_target is not None and pointer_weight > 0:
        named = pointer_target >= 0
        picked = out["pointer"][named, pointer_target[named]]
        pointer = -torch.log(picked.clamp_min(1e-8)).sum() / named.sum().clamp_min(1)
        loss = loss + pointer_weight * pointer
    if not details:
        return loss, {"loss": loss.item()}
    with torch.no_grad():
        near = ((out["arm"].argmax(-1) - t.bins[fr]).abs() <= 1).float().mean(1)
        pred_done = out["done"] > 0
        tgt_done = t.done[idx] > 0.5
        tp = (pred_done & tgt_done).sum().item()
        metrics = {
            "loss": float(loss),
            "arm": float(arm),
            "gripper": float(grip),
            "done": float(done),
            "arm_acc_1bin": float((near * act).sum() / n_act),
            "gripper_acc": float(((out["gripper"].argmax(-1) == t.gripper[fr]).float() * act).sum() / n_act),
            "done_precision": tp / max(1, pred_done.sum().item()),
            "done_recall": tp / max(1, tgt_done.sum().item()),
        }
        if pointer is not None:
            metrics["pointer"] = float(pointer)
    return loss, metrics


def evaluate(model: Any, t: TrainingTensors, names: Any, idx: Any, batch: int = 2048) -> dict[str, float]:
    """The sample-weighted mean of :func:`compute_loss`'s metrics over samples ``idx``, in eval mode, in
    batches; empty for no samples."""
    import torch

    if idx.numel() == 0:
        return {}
    was = model.training
    model.eval()
    sums: dict[str, float] = {}
    with torch.no_grad():
        for i in range(0, idx.numel(), batch):
            part = idx[i : i + batch]
            _, m = compute_loss(model, t, names, part)
            for k, v in m.items():
                sums[k] = sums.get(k, 0.0) + v * part.numel()
    model.train(was)
    return {k: v / idx.numel() for k, v in sums.items()}
