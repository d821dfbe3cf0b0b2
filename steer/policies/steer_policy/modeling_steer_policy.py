"""The STEER state policy network and its inference wrapper (torch is imported here, and only here).

Architecture (:class:`SteerPolicyModel`), sized for CPU inference at batch 1:

- **tokens**: one *instruction* token (MiniLM embedding of the instruction, projected), one *robot* token
  (end-effector pose and gripper, :func:`.features.robot_features`) and one *object* token per object (its
  pose relative to the end effector, :func:`.features.object_features`, plus the projected MiniLM embedding of
  its name). A learned type embedding marks each kind. Objects carry no positional index: the set of objects
  may change between scenes, and an object is found by its name.
- **conditioning**: a small pre-norm transformer encoder over all tokens (the instruction token attends to
  and is attended by the others), and FiLM after every layer: each token is scaled and shifted by
  ``(1 + gamma(instruction), beta(instruction))``, with the FiLM layers initialized to identity.
- **heads** (read from the robot and instruction tokens): RT-1-style discretized actions, ``n_bins`` classes
  for each of the 6 arm dimensions trained with cross-entropy (so multimodal demonstrations are not averaged),
  a separate 2-class gripper head (open/close), and a termination head: the probability that the primitive
  named by the instruction is finished in the current state. The policy acts with each dimension's expected
  bin centre (:func:`mean_actions`).

:class:`SteerPolicy` wraps a trained model for the skill API: ``act(obs, instruction)`` -> ``(7,)`` action and
``done(obs, instruction)`` -> bool, from live :class:`sim_scenes.tabletop.TabletopEnv` observations. Its
gripper command has hysteresis: closing above ``close_threshold``, opening below ``open_threshold``, each
command held for a few steps (:class:`SteerPolicyConfig`).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from steer.policies.steer_policy.configuration_steer_policy import SteerPolicyConfig
from steer.policies.steer_policy.embeddings import TextEmbedder, code_sides
from steer.policies.steer_policy.errors import CheckpointError
from steer.policies.steer_policy.features import observation_arrays, token_features
from steer_common.files import atomic_write

WEIGHTS_FILE = "model.safetensors"
CONFIG_FILE = "config.json"
EMBEDDINGS_FILE = "embeddings.safetensors"


def _mlp(d_in: int, d_hidden: int, d_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(d_in, d_hidden), nn.GELU(), nn.Linear(d_hidden, d_out))


@dataclass(frozen=True)
class Conditioning:
    """What :meth:`SteerPolicyModel.condition` computes from the names and the instruction alone.

    Attributes:
        names: ``(B, K, d_model)`` projected name embeddings (added to the object tokens).
        instruction: ``(B, d_model)`` the instruction token.
        films: per encoder layer, the FiLM ``(gamma, beta)``, each ``(B, d_model)``.
        pointer: ``(B, K)`` the target pointer's weights over the objects.
    """

    names: torch.Tensor
    instruction: torch.Tensor
    films: tuple[tuple[torch.Tensor, torch.Tensor], ...]
    pointer: torch.Tensor


class SteerPolicyModel(nn.Module):
    """Object-centric transformer with instruction FiLM and discretized action heads (module docstring).

    Args:
        config: sizes and discretization (:class:`SteerPolicyConfig`).

    Buffers ``robot_mean/robot_std`` and ``object_mean/object_std`` normalize the token features; training
    sets them from the training split and they are saved with the weights.
    """

    def __init__(self, config: SteerPolicyConfig):
        super().__init__()
        self.config = config
        d = config.d_model
        self.robot_in = _mlp(config.robot_feature_dim, d, d)
        self.object_in = _mlp(config.object_feature_dim, d, d)
        self.name_proj = nn.Linear(config.text_dim, d)
        self.instr_in = _mlp(config.text_dim, d, d)
        self.type_emb = nn.Parameter(torch.zeros(3, d))  # instruction, robot, object
        nn.init.normal_(self.type_emb, std=0.02)
        self.layers = nn.ModuleList(
            nn.TransformerEncoderLayer(
                d,
                config.n_heads,
                dim_feedforward=config.ff_mult * d,
                dropout=config.dropout,
                activation="gelu",
                batch_first=True,
                norm_first=True,
            )
            for _ in range(config.n_layers)
        )
        # Whether these layers meet the conditions under which TransformerEncoderLayer takes its fused
        # inference kernel (see _encoder_layer); an odd head count, for one, does not.
        self._fusable = hasattr(torch, "_transformer_encoder_layer_fwd") and all(
            layer.self_attn.batch_first
            and layer.self_attn.in_proj_bias is not None
            and layer.self_attn._qkv_same_embed_dim
            and layer.activation_relu_or_gelu
            and layer.norm1.eps == layer.norm2.eps
            and layer.self_attn.num_heads % 2 == 0
            for layer in self.layers
        )
        self.films = nn.ModuleList(nn.Linear(config.text_dim, 2 * d) for _ in range(config.n_layers))
        for film in self.films:
            nn.init.zeros_(film.weight)
            nn.init.zeros_(film.bias)
        self.norm = nn.LayerNorm(d)
        # Target pointer: attention from the instruction to the object *names* only, so which object the
        # instruction means is learned from text alone; its pose features then reach the heads directly.
        self.point_q = nn.Linear(config.text_dim, config.pointer_dim)
        self.point_k = nn.Linear(config.text_dim, config.pointer_dim)
        # and, with name_match, how alike the sentence encoder finds the instruction and each name
        self.match_scale = nn.Parameter(torch.tensor(float(config.name_match))) if config.name_match else None
        self.target_in = _mlp(config.object_feature_dim, d, d)
        self.trunk = _mlp(3 * d, 2 * d, d)
        self.arm_head = nn.Linear(d, 6 * config.n_bins)
        self.gripper_head = nn.Linear(d, 2)
        self.done_head = nn.Linear(d, 1)
        self.register_buffer("robot_mean", torch.zeros(config.robot_feature_dim))
        self.register_buffer("robot_std", torch.ones(config.robot_feature_dim))
        self.register_buffer("object_mean", torch.zeros(config.object_feature_dim))
        self.register_buffer("object_std", torch.ones(config.object_feature_dim))

    def set_normalization(self, robot: np.ndarray, objects: np.ndarray) -> None:
        """Set the feature normalization from training features ``(N, R)`` and ``(N, K, O)``."""
        r = torch.as_tensor(robot, dtype=torch.float32)
        o = torch.as_tensor(objects, dtype=torch.float32).reshape(-1, objects.shape[-1])
        self.robot_mean.copy_(r.mean(0))
        self.robot_std.copy_(r.std(0).clamp_min(1e-3))
        self.object_mean.copy_(o.mean(0))
        self.object_std.copy_(o.std(0).clamp_min(1e-3))

    def condition(
        self, names: torch.Tensor, instruction: torch.Tensor, object_mask: torch.Tensor | None = None
    ) -> Conditioning:
        """The part of :meth:`forward` that depends only on the object names and the instruction.

        Within one primitive neither changes, so :class:`SteerPolicy` computes this once and passes it to
        every step's forward (about a third of the network's small matrix products at batch 1).

        Args:
            names: ``(K, text_dim)`` or ``(B, K, text_dim)`` name embeddings.
            instruction: ``(B, text_dim)`` instruction embeddings.
            object_mask: optional ``(B, K)`` bool, True where an object slot is padding.
        """
        b = instruction.shape[0]
        if names.dim() == 2:
            names = names.unsqueeze(0).expand(b, names.shape[0], names.shape[-1])
        score = (self.point_q(instruction).unsqueeze(1) * self.point_k(names)).sum(-1)
        score = score / self.config.pointer_dim**0.5
        if self.match_scale is not None:
            cos = (
                nn.functional.normalize(instruction, dim=-1).unsqueeze(1)
                * nn.functional.normalize(names, dim=-1)
            ).sum(-1)
            score = score + self.match_scale * cos
        if object_mask is not None:
            score = score.masked_fill(object_mask, float("-inf"))
        return Conditioning(
            names=self.name_proj(names),
            instruction=self.instr_in(instruction) + self.type_emb[0],
            films=tuple(tuple(film(instruction).chunk(2, dim=-1)) for film in self.films),
            pointer=torch.softmax(score, dim=-1),
        )

    def forward(
        self,
        robot: torch.Tensor,
        objects: torch.Tensor,
        names: torch.Tensor | None,
        instruction: torch.Tensor | None,
        object_mask: torch.Tensor | None = None,
        conditioning: Conditioning | None = None,
    ) -> dict[str, torch.Tensor]:
        """Logits of every head.

        Args:
            robot: ``(B, robot_feature_dim)`` robot features.
            objects: ``(B, K, object_feature_dim)`` object features.
            names: ``(K, text_dim)`` or ``(B, K, text_dim)`` name embeddings of the objects (None with
                ``conditioning``).
            instruction: ``(B, text_dim)`` instruction embeddings (None with ``conditioning``).
            object_mask: optional ``(B, K)`` bool, True where an object slot is padding.
            conditioning: :meth:`condition` of these ``names`` and ``instruction`` with the same
                ``object_mask``, reused across the steps of a primitive; the outputs are those computed
                without it.

        Returns:
            ``arm`` ``(B, 6, n_bins)``, ``gripper`` ``(B, 2)`` and ``done`` ``(B,)`` logits, and ``pointer``
            ``(B, K)``: the target pointer's weights over the objects.
        """
        b = objects.shape[0]
        if conditioning is None:
            if names is None or instruction is None:
                raise ValueError("forward needs names and instruction, or their conditioning")
            conditioning = self.condition(names, instruction, object_mask)
        c = conditioning
        r = self.robot_in((robot - self.robot_mean) / self.robot_std) + self.type_emb[1]
        obj_n = (objects - self.object_mean) / self.object_std
        o = self.object_in(obj_n) + c.names
        o = o + self.type_emb[2]
        x = torch.cat([c.instruction.unsqueeze(1), r.unsqueeze(1), o], dim=1)
        pad = None
        if object_mask is not None:
            pad = torch.cat([torch.zeros(b, 2, dtype=torch.bool, device=x.device), object_mask], dim=1)
        for layer, (gamma, beta) in zip(self.layers, c.films, strict=True):
            x = self._encoder_layer(layer, x, pad)
            x = x * (1 + gamma.unsqueeze(1)) + beta.unsqueeze(1)
        x = self.norm(x)
        pointer = c.pointer
        target = self.target_in((pointer.unsqueeze(-1) * obj_n).sum(1))
        h = self.trunk(torch.cat([x[:, 1], x[:, 0], target], dim=-1))
        out = {"gripper": self.gripper_head(h), "done": self.done_head(h).squeeze(-1), "pointer": pointer}
        # the arm head last: the order of the matrix products decides which freed buffers they reuse, and
        # with them the alignment that the kernels' rounding depends on (as the shipped weights were trained)
        out["arm"] = self.arm_head(h).view(b, 6, self.config.n_bins)
        return out

    def _encoder_layer(
        self, layer: nn.TransformerEncoderLayer, x: torch.Tensor, pad: torch.Tensor | None
    ) -> torch.Tensor:
        """``layer(x, src_key_padding_mask=pad)``. At inference without padding: the fused kernel that
        ``layer`` itself dispatches to there, called directly.

        Before it takes that fast path, ``TransformerEncoderLayer.forward`` checks a dozen conditions, walking
        its submodules for hooks; at batch 1 the checks add about half the kernel's own time (0.30-0.42 ms a
        layer through it against 0.17-0.28 ms called directly on the 2-core machine). The outputs are the same tensors
        (tested); forward hooks on the layers are not run on this path.
        """
        if (
            pad is not None
            or not self._fusable
            or self.training
            or torch.is_grad_enabled()
            or torch.is_autocast_enabled()
            or not torch.backends.mha.get_fastpath_enabled()
        ):
            return layer(x, src_key_padding_mask=pad)
        a = layer.self_attn
        return torch._transformer_encoder_layer_fwd(
            x,
            a.embed_dim,
            a.num_heads,
            a.in_proj_weight,
            a.in_proj_bias,
            a.out_proj.weight,
            a.out_proj.bias,
            layer.activation_relu_or_gelu == 2,  # gelu
            layer.norm_first,
            layer.norm1.eps,
            layer.norm1.weight,
            layer.norm1.bias,
            layer.norm2.weight,
            layer.norm2.bias,
            layer.linear1.weight,
            layer.linear1.bias,
            layer.linear2.weight,
            layer.linear2.bias,
            None,  # no mask
            None,
        )


# ---------------------------------------------------------------------------------------------------------
# Action discretization


def bin_edges(config: SteerPolicyConfig) -> tuple[np.ndarray, np.ndarray]:
    """``(low (6,), width (6,))`` of the uniform action bins."""
    low = np.asarray(config.action_low, dtype=np.float64)
    high = np.asarray(config.action_high, dtype=np.float64)
    return low, (high - low) / config.n_bins


def actions_to_bins(actions: np.ndarray, config: SteerPolicyConfig) -> np.ndarray:
    """``(N, 6)`` continuous arm actions -> ``(N, 6)`` int64 bin indices (clipped to the range)."""
    low, width = bin_edges(config)
    idx = np.floor((np.asarray(actions)[:, :6] - low) / width)
    return np.clip(idx, 0, config.n_bins - 1).astype(np.int64)


def _bin_centres(config: SteerPolicyConfig) -> np.ndarray:
    """``(6, n_bins)`` the arm action at the centre of every bin."""
    low, width = bin_edges(config)
    return low[:, None] + (np.arange(config.n_bins)[None, :] + 0.5) * width[:, None]


def mean_actions(probs: np.ndarray, config: SteerPolicyConfig) -> np.ndarray:
    """``(..., 6)`` actions: the expected bin centre of each dimension under ``probs`` (``(..., 6, n_bins)``)."""
    return (probs * _bin_centres(config)).sum(-1) / probs.sum(-1)


# ---------------------------------------------------------------------------------------------------------
# Checkpoint files (weights and embeddings in safetensors, config as JSON), each written atomically.


def save_pretrained(
    directory: str | Path, model: SteerPolicyModel, vocabulary: dict[str, np.ndarray]
) -> Path:
    """Write ``model.safetensors`` (config in its metadata), ``config.json`` and ``embeddings.safetensors``.

    Returns:
        The checkpoint directory.
    """
    from safetensors.torch import save_file

    directory = Path(directory)
    cfg_json = model.config.to_json()
    state = {k: v.detach().contiguous().clone() for k, v in model.state_dict().items()}
    atomic_write(directory / WEIGHTS_FILE, lambda p: save_file(state, p, metadata={"config": cfg_json}))
    texts = sorted(vocabulary)
    emb = torch.as_tensor(
        np.stack([vocabulary[t] for t in texts]) if texts else np.zeros((0, model.config.text_dim)),
        dtype=torch.float32,
    )
    atomic_write(
        directory / EMBEDDINGS_FILE,
        lambda p: save_file({"embeddings": emb}, p, metadata={"texts": json.dumps(texts)}),
    )
    atomic_write(directory / CONFIG_FILE, lambda p: Path(p).write_text(cfg_json))
    return directory


def load_pretrained(directory: str | Path) -> tuple[SteerPolicyModel, dict[str, np.ndarray]]:
    """Read a checkpoint directory written by :func:`save_pretrained`; returns ``(model (eval), vocabulary)``.

    The config comes from the weights file's own metadata, so weights and config always agree.

    Raises:
        CheckpointError: files missing, unreadable, or weights that do not fit the config.
    """
    from safetensors import safe_open
    from safetensors.torch import load_file

    directory = Path(directory)
    weights = directory / WEIGHTS_FILE
    if not weights.is_file():
        raise CheckpointError(
            f"{directory} has no {WEIGHTS_FILE}; pass a checkpoint directory written by `steer train`"
        )
    try:
        with safe_open(str(weights), framework="pt") as f:
            meta = f.metadata() or {}
        if "config" not in meta:
            raise CheckpointError(f"{weights} has no config in its metadata; not a steer_policy checkpoint")
        config = SteerPolicyConfig.from_dict(json.loads(meta["config"]))
        state = load_file(str(weights))
    except CheckpointError:
        raise
    except Exception as exc:  # safetensors raises several types for corrupt files
        raise CheckpointError(f"cannot read {weights}: {exc}") from exc
    model = SteerPolicyModel(config)
    try:
        model.load_state_dict(state)
    except RuntimeError as exc:
        raise CheckpointError(f"{weights} does not fit its config: {exc}") from exc
    model.eval()
    vocabulary: dict[str, np.ndarray] = {}
    emb_path = directory / EMBEDDINGS_FILE
    if emb_path.is_file():
        with safe_open(str(emb_path), framework="pt") as f:
            texts = json.loads((f.metadata() or {}).get("texts", "[]"))
            emb = f.get_tensor("embeddings").numpy()
        vocabulary = dict(zip(texts, emb, strict=True))
    return model, vocabulary


# ---------------------------------------------------------------------------------------------------------
# Inference wrapper


@dataclass
class PolicyOutput:
    """Decoded outputs of one step.

    Attributes:
        action: ``(7,)`` action (arm bin centres and gripper -1 open / +1 close).
        arm_probs: ``(6, n_bins)`` probabilities of each arm-dimension bin.
        gripper_close: probability of closing the gripper.
        done: probability that the instructed primitive is finished.
    """

    action: np.ndarray
    arm_probs: np.ndarray
    gripper_close: float
    done: float


class SteerPolicy:
    """A trained STEER policy for live observations: what ``steer.load_policy(path)`` returns.

    Meets :class:`skills_api.backends.PolicyBackend`'s contract: ``reset()``, ``act(obs, instruction)`` ->
    ``(7,)`` action and ``done(obs, instruction)`` -> bool. ``done`` and ``act`` on the same observation object
    share one forward pass, and the network's instruction- and name-only part
    (:meth:`SteerPolicyModel.condition`) is computed once per instruction and set of object names.

    Args:
        model: a trained :class:`SteerPolicyModel` (put in eval mode here).
        embedder: text embedder holding at least the training vocabulary; unseen instructions or object names
            are embedded by MiniLM on first use (loaded lazily).
    """

    def __init__(self, model: SteerPolicyModel, embedder: TextEmbedder):
        self.model = model.eval()
        self.config = model.config
        self.embedder = embedder
        self._last: tuple[Any, str, PolicyOutput] | None = None
        self._closed: bool | None = None  # gripper state this policy commanded; None: read it off the fingers
        self._since_switch = 0  # steps since this policy last switched the gripper command
        self._conditioning_key: tuple[str, ...] | None = None
        self._conditioning_value: Conditioning | None = None

    @classmethod
    def from_pretrained(cls, path: str | os.PathLike[str]) -> SteerPolicy:
        """Load a checkpoint directory (see :func:`load_pretrained`)."""
        model, vocab = load_pretrained(path)
        return cls(model, TextEmbedder(vocab))

    def reset(self) -> None:
        """Forget the cached step and the gripper state (call at the start of each primitive).

        The next step reads the gripper state off the fingers (open at or above ``config.open_width``).
        """
        self._last = None
        self._closed = None
        self._since_switch = 0

    def _gripper(self, close_prob: float, state: np.ndarray) -> float:
        """The gripper command (+1 close / -1 open) for one step: an open gripper closes above
        ``close_threshold``, a closed one opens below ``open_threshold``; a close is kept for
        ``close_hold_steps`` and an open for ``open_hold_steps`` whatever the network says (see
        :class:`SteerPolicyConfig`)."""
        c = self.config
        if self._closed is None:  # a primitive's first step: the fingers say (no hold: it switched earlier)
            self._closed = bool(abs(state[0, 7]) + abs(state[0, 8]) < c.open_width)
            self._since_switch = max(c.close_hold_steps, c.open_hold_steps)
        hold = c.close_hold_steps if self._closed else c.open_hold_steps
        if self._since_switch >= hold:
            closed = close_prob > c.close_threshold if not self._closed else close_prob >= c.open_threshold
            if closed != self._closed:
                self._closed, self._since_switch = closed, 0
        self._since_switch += 1
        return 1.0 if self._closed else -1.0

    def _conditioning(self, names: list[str], instruction: str) -> Conditioning:
        """The network's instruction- and name-only part, recomputed when either changes."""
        key = (instruction, *names)
        if key != self._conditioning_key:
            instruction_emb = code_sides(
                [instruction], self.embedder.embed([instruction]), self.config.side_code
            )
            self._conditioning_value = self.model.condition(
                torch.from_numpy(self.embedder.embed(names)), torch.from_numpy(instruction_emb)
            )
            self._conditioning_key = key
        assert self._conditioning_value is not None
        return self._conditioning_value

    @torch.inference_mode()
    def predict(self, obs: dict[str, Any], instruction: str) -> PolicyOutput:
        """Run the network on one observation (cached per observation object and instruction)."""
        if self._last is not None and self._last[0] is obs and self._last[1] == instruction:
            return self._last[2]
        state, objects, names = observation_arrays(obs)
        robot_np, objects_np = token_features(state, objects, self.config.midline_y)
        robot, objs = torch.from_numpy(robot_np), torch.from_numpy(objects_np)
        out = self.model(robot, objs, None, None, conditioning=self._conditioning(names, instruction))
        arm = torch.softmax(out["arm"][0], dim=-1).numpy()
        grip = float(torch.softmax(out["gripper"][0], dim=-1)[1])
        done = float(torch.sigmoid(out["done"][0]))
        action = np.empty(7)
        action[:6] = mean_actions(arm, self.config)
        action[6] = self._gripper(grip, state)
        result = PolicyOutput(action=action, arm_probs=arm, gripper_close=grip, done=done)
        self._last = (obs, instruction, result)
        return result

    def act(self, obs: dict[str, Any], instruction: str) -> np.ndarray:
        """``(7,)`` action for ``obs`` under ``instruction``."""
        return self.predict(obs, instruction).action.copy()

    def done(self, obs: dict[str, Any], instruction: str) -> bool:
        """Whether the termination head says the instructed primitive is finished."""
        return self.predict(obs, instruction).done > self.config.done_threshold


def load_policy(path: str | os.PathLike[str]) -> SteerPolicy:
    """Load a trained STEER policy from a ``steer train`` checkpoint directory (see :class:`SteerPolicy`)."""
    return SteerPolicy.from_pretrained(path)
