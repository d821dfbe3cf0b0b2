"""Training on more threads with the weights of fewer: the one kernel whose sums depend on the thread count.

torch splits a kernel's work across its threads, and most kernels give every thread whole outputs, so
their results do not depend on how many threads there are. One in this network's training step does not:
LayerNorm's backward sums its weight and bias gradients over the rows of the batch in one partial sum per
thread, then adds the partial sums, so two threads round differently from one (by about 1e-8 here).
Compared on a batch of the recipe's training, every forward output and every other gradient
came out bit for bit the same on one thread and on two (so did the gradient norm and the normalization
statistics on random tensors of up to 400,000 rows); and 300 steps of ``steer train`` with each of the
recipe's three stages' options give the weights of a one-thread run on two threads once LayerNorm's
backward runs on one (tested on a short run). So a run trained on one thread can be trained again on both
cores, to the same weights.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any


@contextlib.contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Run the block with ``n`` torch CPU threads, then restore the count it found."""
    import torch

    before = torch.get_num_threads()
    if n == before:
        yield
        return
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def layer_norm_backward_threads(model: Any, n: int) -> list[Any]:
    """Make every ``nn.LayerNorm`` in ``model`` run its backward on ``n`` threads (module docstring).

    A forward hook on each LayerNorm hooks the backward node of its output: before the node runs, torch's
    thread count is set to ``n``; after it, set back. The rest of the backward, and the forward, keep the
    caller's count. Setting the count costs about half a microsecond. Forwards without gradients (validation)
    are left alone.

    Args:
        model: the module to hook (a :class:`SteerPolicyModel` in training).
        n: threads for LayerNorm's backward (1 gives the sums of a one-thread run).

    Returns:
        The forward hooks' handles: ``handle.remove()`` undoes it.
    """
    import torch

    restore: list[int] = []

    def before_node(grad_outputs: Any) -> None:
        restore.append(torch.get_num_threads())
        torch.set_num_threads(n)

    def after_node(grad_inputs: Any, grad_outputs: Any) -> None:
        torch.set_num_threads(restore.pop())

    def on_forward(module: Any, inputs: Any, output: Any) -> None:
        if output.grad_fn is not None:
            output.grad_fn.register_prehook(before_node)
            output.grad_fn.register_hook(after_node)

    return [m.register_forward_hook(on_forward) for m in model.modules() if isinstance(m, torch.nn.LayerNorm)]
