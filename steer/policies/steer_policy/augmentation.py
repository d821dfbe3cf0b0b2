"""What training varies in a batch's instructions and object names, and how batches are drawn.

Built once per run (:func:`build_augmentation`), drawn per batch (:meth:`Augmentation.draw`), in this order,
each from the run's generator:

1. side generalization (``side_augment``): a grasp naming its side given as the plain "from the side";
2. entity-level paraphrase (``name_augment``): the object acted on named "mug", "pink object", ...;
3. name swap (``name_swap``): every object renamed to a made-up name ("orange bottle"), in the instruction
   and the object tokens alike.

The tables index one text list: the recorded vocabulary, the plain side forms, the paraphrases, then the
renamed texts. ``balance`` reweights which samples are drawn (:func:`balanced_sample_weights`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from relabel.templates import parse_instruction
from steer.policies.steer_policy.errors import TrainingConfigError


def _mention(name: str, text: str) -> re.Match[str] | None:
    """Where ``text`` names ``name`` as whole words ("pink cup" not in "pink cups"), or None."""
    return re.search(rf"\b{re.escape(name)}\b", text)


def _renamed(text: str, name: str, new: str) -> str:
    """``text`` with its first whole-word ``name`` replaced by ``new``."""
    return re.sub(rf"\b{re.escape(name)}\b", new, text, count=1)


def name_augmentation_table(vocabulary: list[str], object_names: list[str]) -> tuple[list[str], np.ndarray]:
    """Paraphrased instructions for entity-level augmentation.

    Each instruction that mentions an object (the object acted on, :func:`relabel.templates.parse_instruction`)
    gets one variant per :func:`relabel.templates.training_name_forms` of that name; instructions that mention
    none keep only themselves.

    Returns:
        ``(texts, table)``: ``texts`` extends ``vocabulary`` with the new instructions; ``table[i]`` holds the
        text indices that may replace instruction ``i`` (padded by repeating ``i``), shape ``(V, M)``.
    """
    from relabel.templates import training_name_forms

    texts = list(vocabulary)
    index = {t: i for i, t in enumerate(texts)}
    rows: list[list[int]] = []
    for i, text in enumerate(vocabulary):
        name = parse_instruction(text, object_names).obj
        row = [i]
        if name is not None:
            for form in training_name_forms(name):
                variant = _renamed(text, name, form)
                if variant not in index:
                    index[variant] = len(texts)
                    texts.append(variant)
                row.append(index[variant])
        rows.append(row)
    width = max(len(r) for r in rows)
    table = np.array([r + [r[0]] * (width - len(r)) for r in rows], dtype=np.int64)
    return texts, table


def name_swap_table(
    texts: list[str], object_names: list[str], pool: list[str]
) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Every instruction with the object it acts on renamed to each made-up name, for ``name_swap``.

    Returns:
        ``(swapped, target, table)``: ``swapped`` the renamed instructions; ``target[i]`` the index in
        ``object_names`` of the object text ``i`` acts on (-1: it names none, or a made-up name is in it);
        ``table[i, q]`` the index in ``swapped`` of text ``i`` with that name replaced by ``pool[q]``
        (0 where ``target[i]`` is -1; never read there), shape ``(len(texts), len(pool))``.
    """
    swapped: list[str] = []
    target = np.full(len(texts), -1, dtype=np.int64)
    table = np.zeros((len(texts), len(pool)), dtype=np.int64)
    for i, text in enumerate(texts):
        name = parse_instruction(text, object_names).obj
        if name is None or any(_mention(q, text) for q in pool):
            continue
        target[i] = object_names.index(name)
        for q, made_up in enumerate(pool):
            table[i, q] = len(swapped)
            swapped.append(_renamed(text, name, made_up))
    return swapped, target, table


def side_generalization(vocabulary: list[str]) -> tuple[list[str], np.ndarray]:
    """The plain form of every instruction that names a grasp's side, for ``side_augment``.

    Returns:
        ``(texts, plain)``: ``texts`` extends ``vocabulary`` with the plain forms not already in it ("grasp
        the pink cup from the side" for "grasp the pink cup from the left side"); ``plain[i]`` is the index
        in ``texts`` of instruction ``i``'s plain form (``i`` itself when it names no side), shape ``(V,)``.
    """
    from relabel.templates import without_side

    texts = list(vocabulary)
    index = {t: i for i, t in enumerate(texts)}
    plain = np.arange(len(vocabulary), dtype=np.int64)
    for i, text in enumerate(vocabulary):
        generic = without_side(text)
        if generic != text:
            if generic not in index:
                index[generic] = len(texts)
                texts.append(generic)
            plain[i] = index[generic]
    return texts, plain


def instruction_kinds(vocabulary: list[str], object_names: list[str]) -> list[str]:
    """The kind of each instruction: its text with the object names replaced by ``{obj}``.

    "reorient the pink cup to be vertical" and "reorient the red can to be vertical" are one kind; "place the
    pink cup near the blue bowl" is "place the {obj} near the {obj}". Longer names are replaced first, so a
    name inside another never splits it; whole words only.
    """
    if not object_names:
        return list(vocabulary)
    names = sorted(object_names, key=len, reverse=True)
    pattern = re.compile(r"\b(?:" + "|".join(re.escape(n) for n in names) + r")\b")
    return [pattern.sub("{obj}", t) for t in vocabulary]


def balanced_sample_weights(
    sample_instr: np.ndarray, vocabulary: list[str], object_names: list[str], balance: float
) -> np.ndarray:
    """``(S,)`` sampling probabilities of the samples: ``count(kind) ** -balance``, normalized.

    ``sample_instr`` indexes ``vocabulary``; counts are over the samples given (the training split).
    """
    kinds = instruction_kinds(vocabulary, object_names)
    kind_ids = {k: i for i, k in enumerate(dict.fromkeys(kinds))}
    of_instr = np.array([kind_ids[k] for k in kinds], dtype=np.int64)
    sample_kind = of_instr[sample_instr]
    counts = np.bincount(sample_kind, minlength=len(kind_ids)).astype(np.float64)
    w = counts[sample_kind] ** -balance
    return w / w.sum()


def pointer_targets(vocabulary: list[str], object_names: list[str]) -> list[int]:
    """The index in ``object_names`` of the object each instruction aims at, the pointer loss's target (-1:
    none): for a place near another object, that one ("place the pink cup near the blue bowl": "blue bowl",
    the object whose pose says where to go once the cup is in hand); otherwise the object acted on."""
    aims = [(p.near or p.obj) for p in (parse_instruction(t, object_names) for t in vocabulary)]
    return [-1 if a is None else object_names.index(a) for a in aims]


@dataclass
class Augmentation:
    """A run's augmentation tables as tensors (module docstring); None or 0 where an option is off."""

    names_emb: Any  # (K, text_dim) the scene names' embeddings
    plain_side: Any  # (V,) index of each recorded instruction's plain side form; None: no named sides
    side_p: float
    paraphrase: Any  # (T, M) text indices that may replace each text
    paraphrase_p: float
    swap_target: Any = None  # (T,) object each text acts on (-1: none); None: no name swap
    swap_table: Any = None  # (T, P) the row of each text renamed to each made-up name
    mentioned: Any = None  # (T, K) whether each text names each object
    pool_emb: Any = None  # (P, text_dim) the made-up names' embeddings
    swap_p: float = 0.0

    def draw(self, instr: Any, gen: Any) -> tuple[Any, Any]:
        """``(instr, names)`` of a batch whose recorded instructions are ``instr`` ``(B,)``: the text rows to
        embed and the object names' embeddings, ``(K, text_dim)`` or per sample ``(B, K, text_dim)``."""
        import torch

        if self.plain_side is not None:
            plain = torch.rand(instr.shape, generator=gen) < self.side_p
            instr = torch.where(plain, self.plain_side[instr], instr)
        if self.paraphrase_p > 0:
            swap = torch.rand(instr.shape, generator=gen) < self.paraphrase_p
            width = self.paraphrase.shape[1]
            alt = self.paraphrase[instr, torch.randint(0, width, instr.shape, generator=gen)]
            instr = torch.where(swap, alt, instr)
        if self.swap_target is None:
            return instr, self.names_emb
        target = self.swap_target[instr]
        renamed = (torch.rand(instr.shape, generator=gen) < self.swap_p) & (target >= 0)
        # distinct made-up names per sample: the first for the object acted on, one per other object
        k = self.names_emb.shape[0]
        made_up = torch.rand(instr.shape[0], self.pool_emb.shape[0], generator=gen).argsort(1)[:, : k + 1]
        # the objects an instruction does not mention are renamed too ("near the blue bowl" keeps its bowl)
        rename = renamed[:, None] & ~self.mentioned[instr]
        names = torch.where(rename[..., None], self.pool_emb[made_up[:, 1:]], self.names_emb)
        rows = renamed.nonzero(as_tuple=True)[0]
        names[rows, target[rows]] = self.pool_emb[made_up[rows, 0]]
        return torch.where(renamed, self.swap_table[instr, made_up[:, 0]], instr), names


def build_augmentation(
    vocabulary: list[str], object_names: list[str], cfg: Any, side_code: float, embedder: Any
) -> tuple[Augmentation, np.ndarray]:
    """The run's :class:`Augmentation` and the embeddings of every text its rows index.

    ``cfg`` is the run's :class:`.train_config.TrainConfig`; ``embedder`` (a :class:`.embeddings.TextEmbedder`)
    embeds the texts and names that the checkpoint keeps; the renamed texts get an embedder of their own
    (training data, not saved with the checkpoint).

    Raises:
        TrainingConfigError: ``name_swap`` with no more made-up names than objects.
    """
    import torch

    from steer.policies.steer_policy.embeddings import TextEmbedder, code_sides

    texts, plain_side = vocabulary, np.arange(len(vocabulary))
    if cfg.side_augment > 0:
        texts, plain_side = side_generalization(vocabulary)
    # only data with named sides draws the extra random numbers: other runs keep their random stream
    has_named_sides = bool((plain_side != np.arange(len(vocabulary))).any())
    if cfg.name_augment > 0:
        texts, paraphrase = name_augmentation_table(texts, object_names)
    else:
        paraphrase = np.arange(len(texts))[:, None]
    instr_emb = code_sides(texts, embedder.embed(texts), side_code)
    aug = Augmentation(
        names_emb=torch.from_numpy(embedder.embed(object_names)),
        plain_side=torch.from_numpy(plain_side) if has_named_sides else None,
        side_p=cfg.side_augment,
        paraphrase=torch.from_numpy(paraphrase),
        paraphrase_p=cfg.name_augment,
    )
    if cfg.name_swap > 0:
        from relabel.templates import swap_names

        pool = swap_names()
        if len(pool) <= len(object_names):  # each sample's objects get distinct made-up names
            raise TrainingConfigError(
                f"name_swap needs more made-up names ({len(pool)}) than objects ({len(object_names)})"
            )
        swapped, swap_target, swap_table = name_swap_table(texts, object_names, pool)
        swap_embedder = TextEmbedder()
        instr_emb = np.concatenate([instr_emb, code_sides(swapped, swap_embedder.embed(swapped), side_code)])
        aug.swap_target = torch.from_numpy(swap_target)
        aug.mentioned = torch.tensor([[_mention(n, t) is not None for n in object_names] for t in texts])
        aug.swap_table = torch.from_numpy(swap_table + len(texts))  # the renamed rows follow the texts
        aug.pool_emb = torch.from_numpy(swap_embedder.embed(pool))
        aug.swap_p = cfg.name_swap
    return aug, instr_emb
