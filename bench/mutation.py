"""Mutation score of the core modules, each against the fast tests that cover it (mutmut 3).

Usage::

    .venv/bin/python bench/mutation.py                 # every module (under an hour on 2 cores)
    .venv/bin/python bench/mutation.py rotations sac   # some of them
    .venv/bin/python bench/mutation.py --list          # the modules and their tests

For each module this copies its top-level package, ``tests/`` and ``pyproject.toml`` into a scratch directory
(``--workdir``, default under the system temp directory), writes a ``setup.cfg`` that tells mutmut to mutate that
one file and to run only the module's test files, and runs ``mutmut run`` there: the working tree is never
touched. The other packages are imported from the editable install, unmutated. mutmut runs the tests in-process
without pytest-xdist, offline (``HF_HUB_OFFLINE=1``), and for each mutant only the tests that called the mutated
function in its clean run. The script prints each module's score (killed / (killed + survived); mutants no test
reaches count as survived) and every surviving mutant's diff, and writes ``--json`` when asked.

mutmut does not mutate functions under a decorator other than ``@staticmethod`` / ``@classmethod``
(``@torch.no_grad()`` methods, for one): their tests still run, but they add no mutants to the score.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Target:
    """One module to mutate and the fast test files that cover it."""

    source: str
    tests: tuple[str, ...]
    # torch is not fork-safe once used: those modules fork each mutant from a clean fork server
    isolation: str = "fork"


TARGETS: dict[str, Target] = {
    "rotations": Target(
        "steer_common/rotations.py",
        ("tests/steer_common/test_rotations.py",),
    ),
    "checkers": Target("sim_scenes/checkers.py", ("tests/sim_scenes/test_checkers.py",)),
    "roam_selection": Target(
        "steer/roam/selection.py", ("tests/steer/roam/test_selection.py",), isolation="forkserver"
    ),
    "roam_finetune": Target(
        "steer/roam/finetune.py", ("tests/steer/roam/test_finetune.py",), isolation="forkserver"
    ),
    "sac": Target("steer/rl/sac.py", ("tests/steer/rl/test_sac.py",), isolation="forkserver"),
    "relabel_events": Target(
        "relabel/events.py",
        ("tests/relabel/test_events.py", "tests/relabel/test_sides.py", "tests/relabel/test_fast_paths.py"),
    ),
    "relabel_anchors": Target("relabel/anchors.py", ("tests/relabel/test_anchors.py",)),
    "relabel_templates": Target(
        "relabel/templates.py",
        (
            "tests/relabel/test_templates.py",
            "tests/relabel/test_language.py",
            "tests/relabel/test_parse_instruction.py",
        ),
    ),
    "sandbox": Target("skills_api/sandbox.py", ("tests/skills_api/test_sandbox.py",)),
    "server_auth": Target("skills_api/server.py", ("tests/skills_api/test_server.py",)),
    "policy_decoding": Target(
        "steer/policies/steer_policy/modeling_steer_policy.py",
        ("tests/steer/policies/steer_policy/test_modeling_steer_policy.py",),
        isolation="forkserver",
    ),
}

# mutmut's exit-code verdicts that count as caught
KILLED = {"killed", "timeout", "caught by type check", "segfault"}


def _prepare(name: str, target: Target, workdir: Path) -> Path:
    """A scratch copy with the module's package, the tests and a mutmut ``setup.cfg``; returns its path."""
    work = workdir / name
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    package = target.source.split("/")[0]
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "assets")
    shutil.copytree(ROOT / package, work / package, ignore=ignore)
    if (ROOT / package / "assets").exists():  # checkpoints some tests load: linked, never mutated
        (work / package / "assets").symlink_to(ROOT / package / "assets")
    shutil.copytree(ROOT / "tests", work / "tests", ignore=ignore)
    shutil.copy2(ROOT / "pyproject.toml", work / "pyproject.toml")
    missing = [t for t in target.tests if not (ROOT / t).is_file()]
    if missing or not (ROOT / target.source).is_file():
        raise SystemExit(f"{name}: missing {target.source if not missing else ', '.join(missing)}")
    lines = "\n    ".join
    (work / "setup.cfg").write_text(
        "[mutmut]\n"
        f"source_paths = {package}\n"
        f"only_mutate = {target.source}\n"
        "pytest_add_cli_args =\n    -p\n    no:xdist\n    -p\n    no:cacheprovider\n    -o\n    addopts=\n"
        f"pytest_add_cli_args_test_selection =\n    {lines(target.tests)}\n"
        f"process_isolation = {target.isolation}\n"
        "use_git_change_detection = false\n"
    )
    return work


def _mutmut(work: Path, *args: str, log: Path | None = None) -> str:
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "PYTHONDONTWRITEBYTECODE": "1"}
    exe = str(Path(sys.executable).with_name("mutmut"))
    out = subprocess.run([exe, *args], cwd=work, env=env, capture_output=True, text=True)
    if log is not None:
        log.write_text(out.stdout + out.stderr)
    if out.returncode != 0:
        raise RuntimeError(
            f"mutmut {' '.join(args)} failed in {work}:\n{out.stdout[-3000:]}{out.stderr[-3000:]}"
        )
    return out.stdout


# Every mutant's verdict and, for those not killed, its diff, read from mutmut's results in one process.
_REPORT = """
import json
from mutmut.mutation.diff_apply import get_diff_for_mutant
from mutmut.mutation.data import SourceFileMutationData
from mutmut.stats import status_by_exit_code
from mutmut.utils.file_utils import walk_mutatable_files
out = {}
for path in walk_mutatable_files():
    m = SourceFileMutationData(path=path)
    m.load()
    for key, code in m.exit_code_by_key.items():
        status = status_by_exit_code[code]
        killed = status in {killed}
        out[key] = [status, "" if killed else get_diff_for_mutant(key, path=m.path)]
print(json.dumps(out))
""".replace("{killed}", repr(KILLED))


def _python(work: Path, code: str) -> str:
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "PYTHONDONTWRITEBYTECODE": "1"}
    out = subprocess.run([sys.executable, "-c", code], cwd=work, env=env, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"reading mutmut's results in {work} failed:\n{out.stderr[-3000:]}")
    return out.stdout


def run_target(name: str, target: Target, workdir: Path, max_children: int) -> dict:
    """Mutate one module; returns its counts, score, wall time and surviving mutants (name and diff)."""
    work = _prepare(name, target, workdir)
    t0 = time.perf_counter()
    _mutmut(work, "run", "--max-children", str(max_children), log=work / "run.log")
    wall = time.perf_counter() - t0
    report = json.loads(_python(work, _REPORT))  # {mutant: [status, diff or ""]}
    statuses = {k: v[0] for k, v in report.items()}
    counts: dict[str, int] = {}
    for s in statuses.values():
        counts[s] = counts.get(s, 0) + 1
    killed = sum(v for k, v in counts.items() if k in KILLED)
    skipped = counts.get("skipped", 0)
    tested = len(statuses) - skipped
    surviving = [k for k, s in statuses.items() if s not in KILLED and s != "skipped"]
    diffs = {k: report[k][1] for k in surviving}
    return {
        "module": target.source,
        "tests": list(target.tests),
        "mutants": len(statuses),
        "counts": counts,
        "score": killed / tested if tested else float("nan"),
        "wall_s": round(wall, 1),
        "surviving": diffs,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("modules", nargs="*", help=f"some of: {', '.join(TARGETS)} (default: all)")
    parser.add_argument("--workdir", type=Path, default=Path(tempfile.gettempdir()) / "steer-mutation")
    parser.add_argument("--max-children", type=int, default=2, help="mutants tested at once (default 2)")
    parser.add_argument("--json", type=Path, help="also write the results here")
    parser.add_argument("--list", action="store_true", help="list the modules and their tests, run nothing")
    parser.add_argument(
        "--tests", nargs="+", help="run these test files instead of the module's (one module)"
    )
    args = parser.parse_args(argv)
    unknown = [m for m in args.modules if m not in TARGETS]
    if unknown:
        parser.error(f"unknown module(s) {', '.join(unknown)}; valid: {', '.join(TARGETS)}")
    names = args.modules or list(TARGETS)
    targets = dict(TARGETS)
    if args.tests:
        if len(names) != 1:
            parser.error("--tests needs exactly one module")
        targets[names[0]] = Target(TARGETS[names[0]].source, tuple(args.tests), TARGETS[names[0]].isolation)
    if args.list:
        for n in names:
            print(f"{n:18s} {targets[n].source}  <-  {' '.join(targets[n].tests)}")
        return 0
    results = {}
    for n in names:
        res = run_target(n, targets[n], args.workdir, args.max_children)
        results[n] = res
        print(
            f"\n== {n} ({res['module']}): score {res['score']:.1%} of {res['mutants']} mutants, {res['wall_s']} s"
        )
        print("   " + ", ".join(f"{k} {v}" for k, v in sorted(res["counts"].items())))
        for diff in res["surviving"].values():
            print(diff.rstrip())
    print("\nmodule              score   mutants  surviving  wall_s")
    for n, r in results.items():
        print(f"{n:18s} {r['score']:6.1%}  {r['mutants']:7d}  {len(r['surviving']):9d}  {r['wall_s']:6.1f}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
