"""Guard rails for the house: the three programs never import each other, only the launcher (tools)
imports them, the shared package imports no program, and the integration marker sits only on tests
that start processes.  Each rule is also run on a small tree that breaks it, so the guard cannot pass
by looking at nothing."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROGRAMS = ("sitl", "autopilot", "guidance")
SHARED = "quadpath_interfaces"
LAUNCHER = "tools"
#: what each top-level package may import from the project
ALLOWED = {
    "sitl": {"sitl", SHARED},
    "autopilot": {"autopilot", SHARED},
    "guidance": {"guidance", SHARED},
    SHARED: {SHARED},
    LAUNCHER: {LAUNCHER, SHARED, *PROGRAMS},
}
STARTS_PROCESSES = ("tools.flight", "tools.launch", "tools.experiments", "tools.runner", "tools.campaign",
                    "tools.bench", "tools.soak", "subprocess", "quadpath_stack")


def project_imports(root: Path, package: str) -> list[tuple[str, int, str]]:
    """(file, line, imported top-level project package) for every import in ``package``."""
    project = set(ALLOWED)
    out = []
    for file in sorted((root / package).rglob("*.py")):
        tree = ast.parse(file.read_text(encoding="utf-8"), filename=str(file))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:  # relative: inside its own package
                    names = [package]
                elif node.module:
                    names = [node.module]
            for name in names:
                top = name.split(".")[0]
                if top in project:
                    out.append((str(file.relative_to(root)), node.lineno, top))
    return out


def violations(root: Path) -> list[str]:
    found = []
    for package, allowed in ALLOWED.items():
        if not (root / package).is_dir():
            continue
        for file, line, top in project_imports(root, package):
            if top not in allowed:
                found.append(f"{file}:{line} imports {top}")
    return found


def test_the_programs_never_import_each_other():
    assert violations(ROOT) == []


def test_the_guard_catches_a_program_importing_another(tmp_path):
    for package in ALLOWED:
        (tmp_path / package).mkdir()
        (tmp_path / package / "__init__.py").write_text("")
    (tmp_path / "autopilot" / "cheat.py").write_text("from guidance.paths import Helix\n")
    (tmp_path / "sitl" / "cheat.py").write_text("import tools.cli\n")
    (tmp_path / SHARED / "cheat.py").write_text("def f():\n    from autopilot import commander\n")
    (tmp_path / "guidance" / "fine.py").write_text("from quadpath_interfaces.frames import flip\nfrom . import x\n")
    assert violations(tmp_path) == ["sitl/cheat.py:1 imports tools", "autopilot/cheat.py:1 imports guidance",
                                    "quadpath_interfaces/cheat.py:2 imports autopilot"]


#: words whose presence in a test (or what it uses) means processes start; "['fly'" is the CLI's fly, unparsed
STARTER_WORDS = ("fly(", "Stack(", "run_campaigns(", "run_leaderboard(", "Runner(", "CampaignStack(", "run_sweep(",
                 "realtime_stack(", "quadpath_stack", "subprocess", "Popen(", "stack_with", "['fly'",
                 "soak_flight(")


def integration_marks(test_file: Path) -> tuple[bool, set[str]]:
    """(marked integration at module level, the test functions that start processes — directly, or
    through a module-level function or fixture they use, transitively — and "!name" for one that is
    marked but starts nothing)."""
    tree = ast.parse(test_file.read_text(encoding="utf-8"))
    module_mark = any(isinstance(n, ast.Assign) and any(getattr(t, "id", "") == "pytestmark" for t in n.targets)
                      and "integration" in ast.unparse(n.value) for n in tree.body)
    functions = {n.name: n for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}

    def starts(name: str, seen: set) -> bool:
        if name in seen or name not in functions:
            return False
        seen.add(name)
        node = functions[name]
        text = ast.unparse(node)
        if any(word in text for word in STARTER_WORDS):
            return True
        used = {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}
        if isinstance(node, ast.FunctionDef):
            used |= {a.arg for a in node.args.args}  # fixtures by argument name
        return any(starts(u, seen) for u in used if u != name)

    starters = set()
    for name, node in functions.items():
        if isinstance(node, ast.FunctionDef) and name.startswith("test_"):
            marked = any("integration" in ast.unparse(d) for d in node.decorator_list)
            if starts(name, set()):
                starters.add(name)
            elif marked:
                starters.add("!" + name)  # marked, but starts nothing
    return module_mark, starters


def test_only_tests_that_start_processes_are_marked_integration():
    wrongly_marked = []
    for test_file in sorted((ROOT / "tests").glob("test_*.py")):
        module_mark, starters = integration_marks(test_file)
        wrongly_marked += [f"{test_file.name}::{n[1:]}" for n in starters if n.startswith("!")]
        if module_mark:
            tree = ast.parse(test_file.read_text(encoding="utf-8"))
            tests = [n.name for n in tree.body if isinstance(n, ast.FunctionDef) and n.name.startswith("test_")]
            wrongly_marked += [f"{test_file.name}::{t} (module mark)" for t in tests if t not in starters]
    assert wrongly_marked == []


@pytest.mark.parametrize("source,bad", [
    ("import pytest\n@pytest.mark.integration\ndef test_a():\n    assert 1 + 1 == 2\n", True),
    ("import pytest\npytestmark = pytest.mark.integration\ndef test_a():\n    assert 1\n", True),
    ("import pytest\n@pytest.mark.integration\ndef test_a(tmp_path):\n    fly(cfg, tmp_path)\n", False),
])
def test_the_marker_guard_catches_a_unit_test_marked_integration(tmp_path, source, bad):
    f = tmp_path / "test_x.py"
    f.write_text(source)
    module_mark, starters = integration_marks(f)
    flagged = any(n.startswith("!") for n in starters) or (module_mark and "test_a" not in starters)
    assert flagged == bad
