"""Training of the STEER state policy (what ``steer train`` runs): the loop.

A run reads its data (:mod:`.data`), builds its augmentation (:mod:`.augmentation`), trains on
:mod:`.losses` and writes checkpoints it can resume (:mod:`.checkpoint`) with a curve (:mod:`.plots`); its
options are :class:`.train_config.TrainConfig`.

Runs are seeded and deterministic: the episode split, the batch sampler (its own ``torch.Generator``),
initialization and dropout all derive from ``seed``. Every ``save_every`` steps, at the end, and on Ctrl-C
or SIGTERM after the current step, the checkpoint directory is brought up to date; ``resume`` continues
from ``train_state.pt`` to the result of a run that was never interrupted.
"""

from __future__ import annotations

import contextlib
import math
import signal
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from steer.policies.steer_policy.augmentation import (
    Augmentation,
    balanced_sample_weights,
    build_augmentation,
    pointer_targets,
)
from steer.policies.steer_policy.checkpoint import (
    CURVE_FILE,
    LOG_FILE,
    TRAIN_STATE_FILE,
    init_lineage,
    load_init,
    load_state,
    save_state,
    write_log,
)
from steer.policies.steer_policy.configuration_steer_policy import SteerPolicyConfig
from steer.policies.steer_policy.data import (
    TrainingData,
    action_range,
    load_training_data,
    merge_training_data,
    split_episodes,
)
from steer.policies.steer_policy.errors import TrainingConfigError
from steer.policies.steer_policy.losses import TrainingTensors, compute_loss, evaluate
from steer.policies.steer_policy.plots import plot_curve
from steer.policies.steer_policy.train_config import TrainConfig

__all__ = ["CURVE_FILE", "LOG_FILE", "TRAIN_STATE_FILE", "TrainConfig", "TrainResult", "lr_at", "train"]


def lr_at(step: int, cfg: TrainConfig) -> float:
    """Linear warmup to ``lr``, then cosine decay to ``0.1 * lr`` at ``steps``."""
    if step < cfg.warmup:
        return cfg.lr * (step + 1) / cfg.warmup
    t = min(1.0, (step - cfg.warmup) / max(1, cfg.steps - cfg.warmup))
    return cfg.lr * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * t)))


@dataclass
class TrainResult:
    """What a run produced.

    Attributes:
        out: checkpoint directory.
        steps: optimizer steps done in total (including before a resume).
        history: ``train`` (per-step loss) and ``val`` (list of ``{step, loss, ...}``) records.
        seconds: wall-clock of this invocation.
        steps_per_second: training throughput of this invocation.
        interrupted: stopped early (Ctrl-C, SIGTERM or ``stop_at``), after saving.
        stop_signal: the signal that stopped it (``SIGINT`` or ``SIGTERM``), None otherwise.
    """

    out: Path
    steps: int
    history: dict[str, Any]
    seconds: float
    steps_per_second: float
    interrupted: bool = False
    stop_signal: int | None = None


@dataclass
class _Run:
    """One run's state between steps: what a step, a validation and a checkpoint need."""

    cfg: TrainConfig
    model: Any
    opt: Any
    gen: Any
    tensors: TrainingTensors
    aug: Augmentation
    train_idx: Any
    val_idx: Any
    val_subset: Any
    sample_weights: Any
    pointer_target: Any
    vocabulary: dict[str, np.ndarray]
    identity: dict[str, Any]
    init_steps: int
    log: Callable[[str], None]
    history: dict[str, Any] = field(default_factory=lambda: {"train": [], "val": []})
    val_seconds: float = 0.0

    def step(self, step: int) -> float:
        """One optimizer step; returns its loss."""
        import torch

        for g in self.opt.param_groups:
            g["lr"] = lr_at(step, self.cfg)
        n = self.cfg.batch_size
        if self.sample_weights is None:
            pick = torch.randint(0, self.train_idx.numel(), (n,), generator=self.gen)
        else:
            pick = torch.multinomial(self.sample_weights, n, replacement=True, generator=self.gen)
        batch_idx = self.train_idx[pick]
        recorded = self.tensors.instr[batch_idx]
        instr, names = self.aug.draw(recorded, self.gen)
        target = None if self.pointer_target is None else self.pointer_target[recorded]
        loss, m = compute_loss(
            self.model, self.tensors, names, batch_idx, instr, target, self.cfg.pointer_loss, details=False
        )
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.model.parameters(), 1.0)
        self.opt.step()
        return m["loss"]

    def validate(self, step: int) -> dict[str, Any]:
        """Validation metrics at ``step`` (every sample at the last step, else the fixed subset); empty
        without validation samples."""
        t0 = time.perf_counter()
        idx = self.val_idx if step == self.cfg.steps else self.val_subset
        v = evaluate(self.model, self.tensors, self.aug.names_emb, idx)
        self.val_seconds += time.perf_counter() - t0
        if not v:
            return {}
        return {"step": step, **v, "samples": int(idx.numel()), "subset": idx.numel() < self.val_idx.numel()}

    def checkpoint(self, step: int) -> None:
        """Inference files, ``train_state.pt`` and the curve for ``step``."""
        import torch

        from steer.policies.steer_policy.modeling_steer_policy import save_pretrained

        out = Path(self.cfg.out)
        self.model.config.steps = self.init_steps + step
        save_pretrained(out, self.model, self.vocabulary)
        state = {"identity": self.identity, "step": step, "model": self.model.state_dict()}
        state |= {"optimizer": self.opt.state_dict(), "generator": self.gen.get_state()}
        state |= {"torch_rng": torch.get_rng_state(), "history": self.history}
        save_state(out, state)
        plot_curve(self.history, out / CURVE_FILE)
        self.log(f"checkpoint at step {step} -> {out}")


def train(
    cfg: TrainConfig,
    progress: bool = True,
    stop_at: int | None = None,
    log: Callable[[str], None] | None = None,
) -> TrainResult:
    """Train a STEER policy (module docstring); returns the result after the final checkpoint.

    Args:
        cfg: the run's options.
        progress: show a tqdm bar.
        stop_at: stop *without saving* after this many total steps (simulates a crash, for tests).
        log: called with one-line messages (validation results, checkpoints).

    Raises:
        TrainingDataError: unusable dataset or labels.
        TrainingResumeError: ``resume`` with no saved state, or a saved state from a different run.
        TrainingConfigError: an option out of its range, or a warm start that does not fit.
    """
    import torch

    from steer.policies.steer_policy.embeddings import TextEmbedder
    from steer.policies.steer_policy.threads import layer_norm_backward_threads
    from steer_common.memory import keep_freed_memory

    cfg.check()
    log = log or (lambda s: None)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    t_start = time.perf_counter()
    init, init_vocabulary = load_init(cfg) if cfg.init is not None else (None, {})  # before the data load
    roots = cfg.dataset_roots()
    parts = [
        load_training_data(r, cfg.labels, cfg.policy.done_window, cfg.midline_y, cfg.close_radius)
        for r in roots
    ]
    data = merge_training_data(parts, roots)
    train_eps, val_eps = split_episodes(data.episode, cfg.val_fraction, cfg.seed)
    frame_is_train = np.isin(data.episode, train_eps)
    policy_cfg = _policy_config(cfg, data, roots, init, frame_is_train)
    embedder = TextEmbedder()
    aug, instr_emb = build_augmentation(
        data.vocabulary, data.object_names, cfg, policy_cfg.side_code, embedder
    )
    train_idx, val_idx, val_subset = _split(data, frame_is_train, cfg)
    sample_weights = None
    if cfg.balance > 0:
        w = balanced_sample_weights(
            data.sample_instr[train_idx.numpy()], data.vocabulary, data.object_names, cfg.balance
        )
        sample_weights = torch.from_numpy(w)
    run = _Run(
        cfg,
        *_model_and_optimizer(cfg, policy_cfg, data, frame_is_train, init),
        torch.Generator().manual_seed(cfg.seed),
        TrainingTensors(data, policy_cfg, instr_emb),
        aug,
        train_idx,
        val_idx,
        val_subset,
        sample_weights,
        torch.tensor(pointer_targets(data.vocabulary, data.object_names)) if cfg.pointer_loss > 0 else None,
        init_vocabulary | embedder.vocabulary,
        cfg.identity(),
        init.config.steps if init is not None else 0,
        log,
    )
    start = _resume(run)
    if start == 0 and not run.history["val"] and val_idx.numel():
        run.history["val"].append(run.validate(0))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.steps, initial=start, desc="train", unit="step")
    run.model.train()
    # LayerNorm's gradient sums as on that many threads, and so their weights (.threads)
    hooks = layer_norm_backward_threads(run.model, cfg.reduce_threads) if cfg.reduce_threads else []
    keep_freed_memory()  # each step frees what the next allocates again: keep it mapped (stage 1: 1.7%)
    step, stop_signal = start, None
    t_loop = time.perf_counter()
    try:
        with _stopped_by_signals() as stopped:
            while step < cfg.steps:
                if stop_at is not None and step >= stop_at:
                    return TrainResult(
                        Path(cfg.out), step, run.history, time.perf_counter() - t_start, 0.0, True
                    )
                loss = run.step(step)
                step += 1
                _after_step(run, step, loss, bar)
                if stopped:
                    run.checkpoint(step)
                    stop_signal = stopped[0]
                    log(f"interrupted: saved step {step}; continue with --resume")
                    break
    finally:
        if bar is not None:
            bar.close()
        for hook in hooks:
            hook.remove()
    loop_s = time.perf_counter() - t_loop
    result = TrainResult(
        out=Path(cfg.out),
        steps=step,
        history=run.history,
        seconds=time.perf_counter() - t_start,
        steps_per_second=(step - start) / loop_s if loop_s > 0 else 0.0,
        interrupted=stop_signal is not None,
        stop_signal=stop_signal,
    )
    write_log(Path(cfg.out), _summary(run, result, data, roots, train_eps, val_eps))
    return result


def _summary(
    run: _Run,
    result: TrainResult,
    data: TrainingData,
    roots: list[str],
    train_eps: np.ndarray,
    val_eps: np.ndarray,
) -> dict[str, Any]:
    """What ``train_log.json`` records of a run."""
    import torch

    return {
        "steps": result.steps,
        "labels": run.cfg.labels,
        "dataset": roots[0] if len(roots) == 1 else roots,
        "options": run.identity,
        "train_episodes": train_eps.tolist(),
        "val_episodes": val_eps.tolist(),
        "vocabulary": data.vocabulary,
        "steps_per_second": result.steps_per_second,
        "seconds": result.seconds,
        # the weights depend on these (.threads), though a resumed run may change them
        "threads": torch.get_num_threads(),
        "reduce_threads": run.cfg.reduce_threads,
        "validation_seconds": run.val_seconds,
        "validation_samples": int(run.val_idx.numel()),
        "first_train_loss": run.history["train"][0] if run.history["train"] else None,
        "last_train_loss": float(np.mean(run.history["train"][-50:])) if run.history["train"] else None,
        "val": run.history["val"],
        **init_lineage(run.cfg),
    }


def _split(data: TrainingData, frame_is_train: np.ndarray, cfg: TrainConfig) -> tuple[Any, Any, Any]:
    """``(train, validation, validation subset)`` sample indices; the subset (``val_samples``) has its own
    random stream, so the training draws stay those of a run without it."""
    import torch

    sample_train = frame_is_train[data.sample_frame]
    train_idx = torch.from_numpy(np.flatnonzero(sample_train))
    val_idx = torch.from_numpy(np.flatnonzero(~sample_train))
    val_subset = val_idx
    if 0 < cfg.val_samples < val_idx.numel():
        keep = np.random.default_rng(cfg.seed).choice(val_idx.numel(), cfg.val_samples, replace=False)
        val_subset = val_idx[torch.from_numpy(np.sort(keep))]
    return train_idx, val_idx, val_subset


def _policy_config(
    cfg: TrainConfig, data: TrainingData, roots: list[str], init: Any, frame_is_train: np.ndarray
) -> SteerPolicyConfig:
    """The checkpoint's config: the run's network and options with the action range of its training frames,
    or a warm start's config (its bins; its side code and name match unless the run gives its own)."""
    if init is None:
        low, high = action_range(data.actions[frame_is_train])
        base = cfg.policy_config().to_dict() | {"action_low": low, "action_high": high}
    else:  # the bins the weights were trained on; actions outside them fall in the end bins
        base = init.config.to_dict() | {"warm_start": str(Path(cfg.init).resolve())}
        if cfg.side_code:  # a side code may be given to weights trained without one (0 keeps theirs)
            base["side_code"] = cfg.side_code
        if cfg.name_match and not init.config.name_match:  # likewise the name-match term
            base["name_match"] = cfg.name_match
    if cfg.close_threshold is not None:
        base["close_threshold"] = cfg.close_threshold
    provenance = {"labels": cfg.labels, "dataset": " + ".join(roots), "seed": cfg.seed}
    return SteerPolicyConfig.from_dict(base | provenance | {"object_names": data.object_names})


def _model_and_optimizer(
    cfg: TrainConfig, policy_cfg: SteerPolicyConfig, data: TrainingData, frame_is_train: np.ndarray, init: Any
) -> tuple[Any, Any]:
    """The seeded model, normalized on the training frames (a warm start's weights and normalization loaded
    over it), and its AdamW (no weight decay on biases, norms and type embeddings)."""
    import torch

    from steer.policies.steer_policy.modeling_steer_policy import SteerPolicyModel

    torch.manual_seed(cfg.seed)
    model = SteerPolicyModel(policy_cfg)
    model.set_normalization(data.robot[frame_is_train], data.objects[frame_is_train])
    if init is not None:  # its weights and its normalization buffers, which the weights were fitted to
        # a name-match term the warm start lacks starts at its configured weight
        missing, _ = model.load_state_dict(init.state_dict(), strict=False)
        if set(missing) - {"match_scale"}:
            raise TrainingConfigError(f"init {cfg.init}: its weights lack {', '.join(sorted(missing))}")
    decay = [p for n, p in model.named_parameters() if p.dim() >= 2 and "type_emb" not in n]
    no_decay = [p for n, p in model.named_parameters() if p.dim() < 2 or "type_emb" in n]
    opt = torch.optim.AdamW(
        [{"params": decay, "weight_decay": cfg.weight_decay}, {"params": no_decay, "weight_decay": 0.0}],
        lr=cfg.lr,
        foreach=True,
    )
    return model, opt


def _resume(run: _Run) -> int:
    """Load the saved state into ``run`` when resuming (checked to be this run's); returns the first step."""
    import torch

    saved = load_state(Path(run.cfg.out), run.identity, run.cfg.resume)
    if saved is None:
        return 0
    run.model.load_state_dict(saved["model"])
    run.opt.load_state_dict(saved["optimizer"])
    run.gen.set_state(saved["generator"])
    torch.set_rng_state(saved["torch_rng"])
    run.history = saved["history"]
    start = int(saved["step"])
    run.log(f"resumed from step {start}")
    return start


def _after_step(run: _Run, step: int, loss: float, bar: Any) -> None:
    """Record the loss; validate and checkpoint when due."""
    run.history["train"].append(loss)
    if bar is not None:
        bar.update(1)
        if step % 20 == 0:
            bar.set_postfix(loss=f"{loss:.3f}")
    if step % run.cfg.eval_every == 0 or step == run.cfg.steps:
        v = run.validate(step)
        if v:
            run.history["val"].append(v)
            run.log(
                f"step {step}: val loss {v['loss']:.3f}  arm acc(+-1 bin) {v['arm_acc_1bin']:.3f}  "
                f"gripper acc {v['gripper_acc']:.3f}  done P/R {v['done_precision']:.2f}/"
                f"{v['done_recall']:.2f}  ({v['samples']:,} samples)"
            )
    if step % run.cfg.save_every == 0 or step == run.cfg.steps:
        run.checkpoint(step)


@contextlib.contextmanager
def _stopped_by_signals() -> Iterator[list[int]]:
    """Ctrl-C and SIGTERM (a supervisor, a session's end) both stop the loop after the current step, which
    then saves, so the run resumes from there: the block gets the list the signals are appended to. Handlers
    can only be set from the main thread; elsewhere the list stays empty."""
    stopped: list[int] = []
    old: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        old = {
            sig: signal.signal(sig, lambda signum, _frame: stopped.append(signum))
            for sig in (signal.SIGINT, signal.SIGTERM)
        }
    try:
        yield stopped
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
