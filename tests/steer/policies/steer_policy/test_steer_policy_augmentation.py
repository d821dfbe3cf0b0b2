"""What training varies in instructions and names, and how it draws samples
(:mod:`steer.policies.steer_policy.augmentation`)."""

from __future__ import annotations

import numpy as np


def test_name_augmentation_table_paraphrases_only_the_object():
    from relabel.templates import EVAL_ADJECTIVE
    from steer.policies.steer_policy.augmentation import name_augmentation_table

    vocab = ["grasp the pink cup from the side", "lift the red can", "knock pink cup over", "wait"]
    texts, table = name_augmentation_table(vocab, ["pink cup", "red can", "cup holder"])
    assert texts[: len(vocab)] == vocab and table.shape[0] == len(vocab)
    side = {texts[i] for i in table[0]}
    assert {
        "grasp the cup from the side",
        "grasp the pink mug from the side",
        "grasp the pink object from the side",
    } <= side
    assert "grasp the small pink cup from the side" in side
    assert not any(EVAL_ADJECTIVE in t for t in texts)  # the evaluation's adjective stays unseen
    assert {texts[i] for i in table[1]} >= {"lift the can", "lift the red tin"}
    assert set(table[3].tolist()) == {3}  # names no object: only itself
    assert all(table[i, 0] == i for i in range(len(vocab)))


def test_name_augmentation_paraphrases_the_object_acted_on_not_the_place_target():
    from steer.policies.steer_policy.augmentation import name_augmentation_table

    texts, table = name_augmentation_table(["place the red can near the blue bowl"], ["red can", "blue bowl"])
    variants = {texts[i] for i in table[0]} - {texts[0]}
    assert "place the red tin near the blue bowl" in variants
    assert all(v.endswith("near the blue bowl") for v in variants)


def test_the_pointer_loss_aims_a_near_instruction_at_its_destination():
    # the place of "move X near Y" goes to Y: a pointer taught X there set the block down where it stood
    from steer.policies.steer_policy.augmentation import pointer_targets

    names = ["green block", "blue bowl", "red can"]
    texts = [
        "place the green block near the blue bowl",
        "move the green block near the blue bowl",  # the coarse task starts by going to the block
        "grasp the green block from the top",
        "place the red can",
        "place the red can near the teal kettle",  # an unknown destination: the object acted on
        "wait",
    ]
    assert pointer_targets(texts, names) == [1, 0, 0, 2, 2, -1]


def test_name_swap_table_renames_the_object_acted_on_to_every_made_up_name():
    from relabel.templates import name_variants, swap_names
    from sim_scenes.tabletop import novel_objects
    from steer.policies.steer_policy.augmentation import name_swap_table

    pool = swap_names()
    novel = {w for spec in novel_objects() for w in spec.name.split()[1:]}
    novel |= {v.split()[-1] for spec in novel_objects() for v in name_variants(spec.name, spec.kind).values()}
    assert len(pool) == len(set(pool)) and not {p.split()[-1] for p in pool} & (
        novel | {"cup", "can", "block"}
    )
    texts = ["place the red can near the blue bowl", "lift the pink mug", "wait", f"lift the {pool[0]}"]
    swapped, target, table = name_swap_table(texts, ["pink cup", "red can", "blue bowl"], pool)
    assert target.tolist() == [1, -1, -1, -1]  # a paraphrase, no object, or already made up: never renamed
    assert table.shape == (4, len(pool)) and len(swapped) == len(pool)
    assert [swapped[table[0, q]] for q in (0, 5)] == [
        f"place the {pool[0]} near the blue bowl",
        f"place the {pool[5]} near the blue bowl",
    ]


def test_side_generalization_maps_named_sides_to_the_plain_form():
    from steer.policies.steer_policy.augmentation import side_generalization

    vocab = [
        "grasp the pink cup from the left side",
        "lift the pink cup",
        "grasp the pink cup from the right side",
        "grasp the red can from the side",
        "grasp the red can from the left side",
    ]
    texts, plain = side_generalization(vocab)
    assert texts[: len(vocab)] == vocab
    assert texts[len(vocab) :] == ["grasp the pink cup from the side"]  # the red can's is already there
    assert [texts[i] for i in plain] == [
        "grasp the pink cup from the side",
        "lift the pink cup",
        "grasp the pink cup from the side",
        "grasp the red can from the side",
        "grasp the red can from the side",
    ]
    same, ident = side_generalization(["lift the pink cup", "grasp the red can from the top"])
    assert same == ["lift the pink cup", "grasp the red can from the top"] and ident.tolist() == [0, 1]


def test_balanced_sampling_gives_each_instruction_kind_its_share():
    from steer.policies.steer_policy.augmentation import balanced_sample_weights, instruction_kinds

    vocab = [
        "reorient the pink cup to be vertical",
        "reorient the red can to be vertical",
        "lift the pink cup",
    ]
    names = ["pink cup", "red can", "cup"]  # "cup" inside "pink cup" must not split it
    assert instruction_kinds(vocab, names) == ["reorient the {obj} to be vertical"] * 2 + ["lift the {obj}"]
    # 1 vertical sample for the cup, 1 for the can, 8 lifts: the two kinds are 2 and 8 samples
    instr = np.array([0, 1] + [2] * 8)
    assert np.allclose(balanced_sample_weights(instr, vocab, names, 0.0), 0.1)  # uniform over samples
    w = balanced_sample_weights(instr, vocab, names, 1.0)
    assert np.isclose(w[:2].sum(), 0.5) and np.isclose(w[2:].sum(), 0.5)  # uniform over kinds
    half = balanced_sample_weights(instr, vocab, names, 0.5)
    assert np.isclose(half[:2].sum() / half[2:].sum(), (2 / 8) ** 0.5)
