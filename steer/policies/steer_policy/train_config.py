"""The options of a training run, each defined once: :class:`TrainConfig`'s fields carry their help text and
range, and ``steer train``'s flags, its ``--config`` YAML files (``recipes/``) and the range checks are
generated from them. No torch here, so ``steer train --help`` stays light.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from steer.policies.steer_policy.configuration_steer_policy import LABEL_KINDS, SteerPolicyConfig
from steer.policies.steer_policy.errors import TrainingConfigError

#: Training options that end up in the checkpoint's :class:`SteerPolicyConfig` under the same name.
POLICY_OPTIONS = ("midline_y", "side_code", "name_match")

#: Options left out of a run's identity at these values, the ones runs had before the options existed, so
#: that those runs resume.
_LEFT_OUT_AT = {
    **dict.fromkeys(("balance", "close_radius", "name_swap", "pointer_loss", "side_code", "name_match"), 0.0),
    "init": None,
    "close_threshold": None,
    "side_augment": 0.5,
}


def _left_out(name: str, value: Any) -> bool:
    return name in _LEFT_OUT_AT and value == _LEFT_OUT_AT[name]


def _option(default: Any, help: str, low: float | None = None, high: float | None = None, **meta: Any) -> Any:
    """A :class:`TrainConfig` field: ``help`` for ``--help``, its range ``[low, high]`` (``high_open``: below
    ``high``), and ``choices``, ``metavar``, ``nargs`` and ``parse`` (the flag's type) for argparse."""
    return field(default=default, metadata=meta | {"help": help, "low": low, "high": high})


def _probability(default: float, help: str) -> Any:
    return _option(default, help, 0.0, 1.0, metavar="P")


def _float_or_none(text: str) -> float | None:
    if text.lower() == "none":
        return None
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number or 'none', got {text!r}") from None


@dataclass
class TrainConfig:
    """Options of one training run (``steer train``); each field's metadata holds its help text and range.

    ``policy`` is no option: the network sizes (its :data:`POLICY_OPTIONS` come from here, its action range
    from the data).
    """

    dataset: list[Path] = _option(
        MISSING,
        "LeRobot v3 dataset root (relabeled for dense labels); several train as one (episodes renumbered, "
        "vocabularies merged; the same objects)",
        metavar="DIR",
        parse=Path,
        nargs="+",
    )
    out: Path = _option(MISSING, "checkpoint directory to write", metavar="CKPT", parse=Path)
    labels: str = _option(
        "dense",
        "dense relabeled instructions (STEER) or the coarse task (RT-1 baseline)",
        choices=LABEL_KINDS,
    )
    steps: int = _option(3000, "optimizer steps in total", 1)
    batch_size: int = _option(128, "samples per step", 1)
    lr: float = _option(1e-3, "peak learning rate (linear warmup, cosine decay to 10%)", 0.0)
    warmup: int = _option(100, "learning-rate warmup steps", 1)
    weight_decay: float = _option(1e-4, "AdamW weight decay (not on biases, norms, type embeddings)", 0.0)
    seed: int = _option(2, "seed of the split, initialization, sampling and dropout")
    val_fraction: float = _option(
        0.15, "fraction of episodes held out for validation", 0.0, 1.0, high_open=True
    )
    eval_every: int = _option(1000, "validation interval in steps (changes no weight)", 1)
    val_samples: int = _option(
        5000,
        "validate on a fixed subset of N samples (drawn from the seed), at the last step on all of them (0: "
        "all every time; the weights are the same either way)",
        0,
        metavar="N",
    )
    save_every: int = _option(500, "checkpoint interval in steps", 1)
    resume: bool = _option(False, "continue the run saved in --out (to the weights of an uninterrupted run)")
    name_augment: float = _probability(
        0.3, "chance that a training instruction names its object by a paraphrase ('mug', 'pink object')"
    )
    side_augment: float = _probability(
        0.5,
        "chance that a grasp naming its side ('from the left side') is given as the plain 'from the side'",
    )
    name_swap: float = _probability(
        0.0,
        "chance that a sample's objects get made-up names ('orange bottle'), in instruction and tokens alike, "
        "so the policy finds objects by names it never saw",
    )
    pointer_loss: float = _option(
        0.0,
        "weight of a cross-entropy term teaching the target pointer the object an instruction aims at",
        0.0,
        metavar="W",
    )
    balance: float = _option(
        0.5,
        "draw samples with probability count(kind)**-A, a kind being the instruction with its object names "
        "taken out: 0 uniform over samples, 1 over kinds",
        0.0,
        1.0,
        metavar="A",
    )
    init: Path | None = _option(
        None,
        "warm start from this checkpoint (weights, bins, normalization; same labels and --midline-y)",
        metavar="CKPT",
        parse=Path,
    )
    close_radius: float = _option(
        0.0,
        "also label 'close' the open frames before each demonstrated close within M metres (and 0.1 rad) "
        "of its pose (0: the recorded labels)",
        0.0,
        0.05,
        metavar="M",
    )
    close_threshold: float | None = _option(
        None,
        "gripper-close probability the checkpoint closes at (inference only; none: 0.05, or the --init's)",
        0.0,
        1.0,
        metavar="P",
        parse=_float_or_none,
    )
    midline_y: float | None = _option(
        0.0,
        "world y of the robot's midline, for the object side feature (none: no such feature)",
        metavar="Y|none",
        parse=_float_or_none,
    )
    side_code: float = _option(
        0.0,
        "length of the direction of its own that a named side gets in the instruction embedding (0: none; "
        "with --init, 0 keeps the warm start's)",
        0.0,
        metavar="C",
    )
    name_match: float = _option(
        0.0,
        "starting scale of the encoder's instruction-to-name similarity in the target pointer (0: none; with "
        "--init, 0 keeps the warm start's)",
        0.0,
        metavar="S",
    )
    threads: int | None = _option(None, "torch CPU threads (default: torch's choice)", 1, parse=int)
    reduce_threads: int = _option(
        0,
        "run LayerNorm's backward, whose sums depend on the thread count, on N threads (--threads 2 "
        "--reduce-threads 1: a one-thread run's weights; 0: on --threads)",
        0,
        metavar="N",
    )
    policy: SteerPolicyConfig = field(default_factory=SteerPolicyConfig, metadata={"option": False})

    def __post_init__(self) -> None:
        if not isinstance(self.dataset, list | tuple):
            self.dataset = [self.dataset]

    def check(self) -> None:
        """Raise :class:`TrainingConfigError` for the first option out of its range."""
        for f in option_fields():
            value, m = getattr(self, f.name), f.metadata
            if value is None or isinstance(value, bool | str | list | Path):
                continue
            low, high = m["low"], m["high"]
            if high is None and low is not None and value < low:
                raise TrainingConfigError(f"{f.name} must be >= {low}, got {value}")
            if high is not None and not (low <= value < high if m.get("high_open") else low <= value <= high):
                span = f"[{low}, {high})" if m.get("high_open") else f"[{low}, {high}]"
                raise TrainingConfigError(f"{f.name} must be in {span}, got {value}")

    def policy_config(self) -> SteerPolicyConfig:
        """``policy`` with this run's :data:`POLICY_OPTIONS` (its object feature width to fit)."""
        options = {k: getattr(self, k) for k in POLICY_OPTIONS}
        return SteerPolicyConfig.from_dict(self.policy.to_dict() | options | {"object_feature_dim": None})

    def identity(self) -> dict[str, Any]:
        """The fields a resumed run must share with the saved one (all but the steps, paths, intervals and
        thread counts; :data:`_LEFT_OUT_AT`)."""
        d = asdict(self)
        for k in (
            "steps",
            "resume",
            "out",
            "eval_every",
            "val_samples",
            "save_every",
            "threads",
            "reduce_threads",
        ):
            d.pop(k)
        for k in POLICY_OPTIONS:
            d.pop(k)
        d["policy"] = {k: v for k, v in self.policy_config().to_dict().items() if not _left_out(k, v)}
        d = {k: v for k, v in d.items() if not _left_out(k, v)}
        if "init" in d:
            d["init"] = str(Path(d["init"]).resolve())
        roots = self.dataset_roots()
        d["dataset"] = roots[0] if len(roots) == 1 else roots  # one root stays a string: older runs resume
        return json.loads(json.dumps(d, default=str))

    def dataset_roots(self) -> list[str]:
        """The dataset roots, resolved, in the order given."""
        return [str(Path(p).resolve()) for p in self.dataset]


def option_fields() -> list[Any]:
    """The :class:`TrainConfig` fields that are options (every one but ``policy``)."""
    return [f for f in fields(TrainConfig) if f.metadata.get("option", True)]


def add_options(parser: argparse.ArgumentParser) -> None:
    """One flag per option (``close_radius`` -> ``--close-radius``); a flag not given stays unset, so that
    :func:`config_from` can tell it from one that repeats the default."""
    for f in option_fields():
        m = f.metadata
        default = None if f.default is MISSING else f.default
        shown = "" if default is None or isinstance(default, bool) else f" (default {default})"
        help_text = (m["help"] + shown).replace("%", "%%")  # argparse formats help with %
        kw: dict[str, Any] = {"dest": f.name, "default": argparse.SUPPRESS, "help": help_text}
        if f.type == "bool":
            kw["action"] = "store_true"
        else:
            kw["type"] = m.get("parse") or type(default)
            kw |= {k: m[k] for k in ("choices", "metavar", "nargs") if k in m}
        parser.add_argument("--" + f.name.replace("_", "-"), **kw)


def read_recipe(path: str | Path) -> dict[str, Any]:
    """The options a YAML recipe file sets (``recipes/*.yaml``: ``option: value`` lines, option names as
    the :class:`TrainConfig` fields).

    Raises:
        TrainingConfigError: the file is missing, not YAML, not a mapping, or names an unknown option.
    """
    import yaml

    try:
        data = yaml.safe_load(Path(path).read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise TrainingConfigError(f"--config {path}: cannot read it ({exc})") from None
    names = [f.name for f in option_fields()]
    if not isinstance(data, dict):
        raise TrainingConfigError(
            f"--config {path}: expected 'option: value' lines, got {type(data).__name__}"
        )
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise TrainingConfigError(f"--config {path}: unknown option(s) {unknown}; valid: {', '.join(names)}")
    return data


def config_from(args: argparse.Namespace) -> TrainConfig:
    """The run's :class:`TrainConfig`: the defaults, then the ``--config`` file's options, then the flags given.

    Raises:
        TrainingConfigError: a bad recipe file, a missing ``--dataset``/``--out``, or an option out of range.
    """
    recipe = read_recipe(args.config) if getattr(args, "config", None) else {}
    values = {f.name: _typed(f, recipe[f.name]) for f in option_fields() if f.name in recipe}
    values |= {f.name: getattr(args, f.name) for f in option_fields() if hasattr(args, f.name)}
    for name in ("dataset", "out"):
        if values.get(name) is None:
            raise TrainingConfigError(f"--{name} is required (on the command line or in the --config file)")
    cfg = TrainConfig(**values)
    cfg.check()
    return cfg


def _typed(f: Any, value: Any) -> Any:
    """A recipe file's value as the flag's type would give it: paths, and floats for the float options
    (YAML reads ``10`` as an int and ``3e-4`` as text)."""
    parse = f.metadata.get("parse") or type(f.default)
    if value is None or isinstance(value, bool) or parse in (bool, str):
        return value
    try:
        if parse is Path:
            return [Path(p) for p in value] if isinstance(value, list) else Path(value)
        return float(value) if parse in (float, _float_or_none) else int(value)
    except (TypeError, ValueError):
        raise TrainingConfigError(f"{f.name} must be a number, got {value!r} in the --config file") from None


def as_flags(exc: TrainingConfigError) -> str:
    """The error's message with the option it starts with spelled as ``steer train``'s flag."""
    message = str(exc)
    name = message.split(" ", 1)[0].rstrip(":")
    if name in {f.name for f in option_fields()}:
        return "--" + name.replace("_", "-") + message[len(name) :]
    return message
