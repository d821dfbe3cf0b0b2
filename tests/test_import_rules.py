"""The import rules the README states, checked on every module's imports (top level and inside functions)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OURS = {"steer", "relabel", "sim_scenes", "skills_api", "planner_prompts", "steer_common"}
# What each package may import besides itself (the `steer` command is checked apart).
ALLOWED = {
    "steer_common": set(),
    "planner_prompts": set(),
    "sim_scenes": {"steer_common"},
    "relabel": {"steer_common"},
    "steer": {"relabel", "sim_scenes", "steer_common"},
    "skills_api": {"steer", "relabel", "sim_scenes", "planner_prompts", "steer_common"},
}


def _imports(path: Path) -> list[tuple[int, str]]:
    """``(line, dotted module)`` of every absolute import in ``path``."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.lineno, node.module))
    return found


def _is_command(path: Path) -> bool:
    rel = path.relative_to(ROOT).as_posix()
    return rel == "steer/cli.py" or rel.startswith("steer/commands/")


def test_packages_import_only_down_the_data_flow():
    wrong = []
    for package, allowed in ALLOWED.items():
        for path in sorted((ROOT / package).rglob("*.py")):
            if _is_command(path):
                continue
            for line, module in _imports(path):
                top = module.split(".")[0]
                if module == "steer.commands" or module.startswith(("steer.commands.", "steer.cli")):
                    wrong.append(f"{path.relative_to(ROOT)}:{line} imports {module} (only the CLI may)")
                elif top in OURS and top != package and top not in allowed:
                    wrong.append(f"{path.relative_to(ROOT)}:{line} imports {module}")
    assert not wrong, "imports against the data flow:\n" + "\n".join(wrong)


def test_the_rule_checker_sees_a_wrong_import(tmp_path):
    bad = tmp_path / "m.py"
    bad.write_text("def f():\n    from skills_api import session\n")
    assert _imports(bad) == [(2, "skills_api")]
