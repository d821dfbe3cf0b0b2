"""planner_prompts: the system prompt comes from the API description it is given; examples and the store."""

from __future__ import annotations

import ast

from planner_prompts import ProgramStore, build_messages, load_examples, render_system_prompt, select_examples
from skills_api import api_description
from skills_api.session import Session


def test_system_prompt_is_generated_from_the_api() -> None:
    api = api_description()
    prompt = render_system_prompt(api, load_examples())
    for name in ("grasp", "lift", "reorient", "place", "objects"):
        doc = " ".join((getattr(Session, name).__doc__ or "").split())
        assert doc in prompt
    assert 'valid approach: "top-down", "side", "diagonal"' in prompt
    assert 'valid to: "horizontal", "vertical"' in prompt
    assert "place(obj: str, near: str | None = None) -> CallResult" in prompt
    fake = [{"name": "wave", "signature": "wave(times: int) -> None", "doc": "Wave.", "choices": {}}]
    assert "wave(times: int) -> None" in render_system_prompt(fake)


def test_builtin_examples_are_valid_programs_and_not_pouring() -> None:
    examples = load_examples()
    assert len(examples) >= 4
    for ex in examples:
        ast.parse(ex.program)
        assert ex.task and "pour" not in ex.task  # pouring stays zero-shot until a success is stored


def test_store_feeds_successes_back_first(tmp_path) -> None:
    store = ProgramStore(tmp_path / "s.jsonl")
    assert store.examples() == []
    store.add("pour the cup", 'grasp("pink cup", "side")\n')
    store.add("pour the cup", 'grasp("pink cup", "side")')  # duplicate skipped
    (tmp_path / "s.jsonl").open("a").write("not json\n")
    assert len(store) == 1
    chosen = select_examples(load_examples(), store, k=3)
    assert chosen[0].task == "pour the cup" and chosen[0].source.startswith("store:")
    assert len(chosen) == 3


def test_messages() -> None:
    msgs = build_messages("SYS", "pour", "- 'pink cup'", "data:image/png;base64,AA")
    assert msgs[0] == {"role": "system", "content": "SYS"}
    assert msgs[1]["content"][0]["text"] == "Task: pour\n\nObjects in the scene:\n- 'pink cup'"
    assert build_messages("SYS", "pour")[1]["content"] == "Task: pour"


def test_store_and_selection_keep_the_newest_of_each_program(tmp_path) -> None:
    from planner_prompts import Example

    store = ProgramStore(tmp_path / "s.jsonl")
    for task, program in (("t1", "lift('a')"), ("t2", "lift('b')"), ("t3", "lift('a')")):
        store.add(task, program)
    assert [(e.task, e.program) for e in store.examples()] == [("t3", "lift('a')\n"), ("t2", "lift('b')\n")]
    assert [e.task for e in store.examples(1)] == ["t3"]
    builtin = [Example("b", "lift('b')\n", "builtin"), Example("c", "lift('c')\n", "builtin")]
    assert [e.task for e in select_examples(builtin, store, k=3, store_k=1)] == ["t3", "b", "c"]
    assert [e.task for e in select_examples(builtin, store, k=3, store_k=2)] == ["t3", "t2", "c"]
    assert [e.task for e in select_examples(builtin, store, k=2, store_k=2)] == ["t3", "t2"]
    assert [e.task for e in select_examples(builtin, None, k=6)] == ["b", "c"]
