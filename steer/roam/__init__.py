"""ROAM on the Go1-class quadruped: prior behaviors, critic fine-tuning, value-based selection, single lives.

- :mod:`steer.roam.behaviors`: a set of prior behaviors (SAC agent + its last transitions) on disk, shipped
  under ``steer/assets/roam/<suite>`` (:func:`~steer.roam.behaviors.default_dir`).
- :mod:`steer.roam.pretrain`: the base walking policy, then one behavior per prior condition
  (``steer roam pretrain``).
- :mod:`steer.roam.finetune`: ROAM's ``(1 - beta) * Bellman + beta * cross-entropy`` critic fine-tuning over the
  behaviors' values.
- :mod:`steer.roam.selection`: every behavior's ``V_i(s)`` in one batched forward and the softmax selection.
- :mod:`steer.roam.deploy`: one life of ROAM or a baseline (:data:`~steer.roam.deploy.METHODS`) under the
  suite's test schedule (``steer roam deploy``).
- :mod:`steer.roam.ceiling`: the oracle told which condition is active, a bound on selection.
- :mod:`steer.roam.bench`: every method over several lives in the paper's terms (``steer roam bench``).
- :mod:`steer.roam.report`: bench reports combined, the table and the plot (``steer roam report``).
- :mod:`steer.roam.errors`: :class:`RoamError` and its subclasses.

The names below are importable from ``steer.roam`` itself. Importing this package does not import torch: each
name other than the errors loads its submodule (and torch with most of them) on first use, so
``steer.roam.report`` and ``steer.roam.errors`` stay light.
"""

from __future__ import annotations

from steer.roam.errors import BehaviorSetError, ReportError, RoamError
from steer_common.lazy import lazy_exports

#: Public name -> the submodule that defines it (imported when the name is first read).
_LAZY: dict[str, str] = {
    **dict.fromkeys(("Behavior", "BehaviorSet", "default_dir"), "behaviors"),
    **dict.fromkeys(("PretrainConfig",), "pretrain"),  # not the function pretrain: the submodule's name
    **dict.fromkeys(("FinetuneConfig", "finetune_critics", "finetuned_dir", "roam_agents"), "finetune"),
    **dict.fromkeys(("BehaviorStack", "FastValues", "softmax_probs"), "selection"),
    **dict.fromkeys(
        ("CEILINGS", "METHODS", "DeployConfig", "LifeResult", "make_life_env", "prepare", "run_life"),
        "deploy",
    ),
    **dict.fromkeys(("Probe", "probe_behaviors"), "ceiling"),
    **dict.fromkeys(("run_bench",), "bench"),
    **dict.fromkeys(("combine_reports", "format_table", "plot_report"), "report"),
}


__all__ = ["BehaviorSetError", "ReportError", "RoamError", *_LAZY]

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, __all__)
