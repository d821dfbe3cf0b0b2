"""The training curve: ``training_curve.png`` in every checkpoint directory."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from steer_common.files import atomic_write


def plot_curve(history: dict[str, Any], path: Path) -> None:
    """Training-curve PNG: per-step train loss (and its moving average) and validation loss."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    train = np.asarray(history.get("train", []), dtype=np.float64)
    fig, ax = plt.subplots(figsize=(7, 4))
    if train.size:
        steps = np.arange(1, train.size + 1)
        ax.plot(steps, train, color="tab:blue", alpha=0.25, lw=0.8, label="train (step)")
        w = max(1, train.size // 50)
        smooth = np.convolve(train, np.ones(w) / w, mode="valid")
        ax.plot(steps[w - 1 :], smooth, color="tab:blue", label=f"train ({w}-step mean)")
    val = [v for v in history.get("val", []) if "loss" in v]
    part = [v for v in val if v.get("subset")]
    full = [v for v in val if not v.get("subset")]
    if part:
        label = f"validation ({part[0]['samples']:,} of its samples)"
        ax.plot([v["step"] for v in part], [v["loss"] for v in part], "o-", color="tab:orange", label=label)
    if full:
        label = "validation (all samples)"
        ax.plot([v["step"] for v in full], [v["loss"] for v in full], "s", color="tab:red", label=label)
    ax.set_xlabel("step")
    ax.set_ylabel("loss (arm CE + gripper CE + done BCE)")
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    atomic_write(path, lambda p: fig.savefig(p, format="png", dpi=110))
    plt.close(fig)
