"""The house rules of the layout, checked on the source (docs/architecture.md, "Dependencies").

Every import is read from the syntax tree, function-level imports included (a cycle hidden in a
function is still a cycle), relative imports resolved:
- one way only: irl -> planners -> atc_env, and inside the packages the wings' own order
  (commands on top of irl; agents -> search -> heuristics -> planners.primitives; the
  environments on top of atc_env's data and core);
- no import cycle among modules;
- no torch below irl, no `print(` in atc_env/ and planners/ (they log), no module over 450 lines;
- no comment or docstring of the code cites the README (it cites docs/).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("atc_env", "planners", "irl")
MAX_LINES = 450

# (importer prefix, imported prefix) pairs that must never occur: the layers, lowest last.
FORBIDDEN = [
    ("atc_env", "planners"),
    ("atc_env", "irl"),
    ("planners", "irl"),
    ("atc_env.data", "atc_env.envs"),
    ("atc_env.routing", "atc_env.envs"),
    ("atc_env.costs", "atc_env.envs"),
    ("planners.heuristics", "planners.search"),
    ("planners.heuristics", "planners.agents"),
    ("planners.search", "planners.agents"),
    ("planners.primitives", "planners.search"),
    ("planners.primitives", "planners.heuristics"),
]
COMMANDS = "irl.commands"  # the top floor: nothing else imports it


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def source_files() -> list[Path]:
    return sorted(p for package in PACKAGES for p in (ROOT / package).rglob("*.py"))


def imports_of(path: Path) -> set[str]:
    """Every module `path` imports, at any depth of its syntax tree (absolute names)."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            found.add(target)
            found.update(
                f"{target}.{alias.name}" for alias in node.names
            )  # `from pkg import module`
    return found


def graph() -> dict[str, set[str]]:
    modules = {module_name(p): p for p in source_files()}
    return {
        name: {m for m in imports_of(path) if m in modules and m != name}
        for name, path in modules.items()
    }


def _under(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def test_dependencies_run_one_way():
    bad = [
        f"{a} imports {b}"
        for a, targets in graph().items()
        for b in targets
        for low, high in FORBIDDEN
        if _under(a, low) and _under(b, high)
    ]
    bad += [
        f"{a} imports {b}"
        for a, targets in graph().items()
        for b in targets
        if _under(b, COMMANDS) and not _under(a, COMMANDS)
    ]
    assert not bad, "imports against the layers:\n" + "\n".join(sorted(bad))


def find_cycles(edges: dict[str, set[str]]) -> list[str]:
    """Import cycles of a module graph (depth-first search; a package importing its own
    submodule is its interface, not a dependency, and is skipped)."""
    state: dict[str, int] = {}
    cycles = []

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(edges.get(node, ())):
            if _under(nxt, node) and node.count(".") < nxt.count("."):
                continue
            if state.get(nxt) == 1:
                cycles.append(" -> ".join(stack[stack.index(nxt) :] + [nxt]))
            elif nxt not in state:
                visit(nxt, stack + [nxt])
        state[node] = 2

    for node in sorted(edges):
        if node not in state:
            visit(node, [node])
    return cycles


def test_no_import_cycle_even_inside_functions():
    cycles = find_cycles(graph())
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


@pytest.mark.parametrize("package", ["atc_env", "planners"])
def test_lower_floors_neither_print_nor_import_torch(package):
    for path in (ROOT / package).rglob("*.py"):
        tree = ast.parse(path.read_text(), str(path))
        calls = [
            n.lineno
            for n in ast.walk(tree)
            if isinstance(n, ast.Call) and getattr(n.func, "id", None) == "print"
        ]
        assert not calls, (
            f"{path.relative_to(ROOT)} prints (lines {calls}): log or return data instead"
        )
        torch = [m for m in imports_of(path) if _under(m, "torch")]
        assert not torch, f"{path.relative_to(ROOT)} imports {torch}: torch stays in irl"


def test_modules_stay_small():
    big = {
        str(p.relative_to(ROOT)): n
        for p in source_files()
        if (n := len(p.read_text().splitlines())) > MAX_LINES
    }
    assert not big, f"modules over {MAX_LINES} lines (split them by concern): {big}"


def readme_citations(path: Path) -> list[int]:
    """Lines of `path` whose comment or docstring names the README (code cites docs/ instead)."""
    import io
    import tokenize

    lines = []
    for token in tokenize.generate_tokens(io.StringIO(path.read_text()).readline):
        if token.type in (tokenize.COMMENT, tokenize.STRING) and "README" in token.string:
            lines.append(token.start[0])
    return lines


def test_code_cites_docs_not_the_readme(tmp_path):
    found = {
        str(p.relative_to(ROOT)): n
        for folder in (*PACKAGES, "benchmarks", "examples")
        for p in (ROOT / folder).rglob("*.py")
        if (n := readme_citations(p))
    }
    assert not found, f"comments citing the README (cite a docs/ section): {found}"
    probe = tmp_path / "probe.py"
    probe.write_text('x = 1  # see README, "Data"\n')
    assert readme_citations(probe) == [1]  # the check can fail


def test_the_checks_see_what_they_check(tmp_path):
    """The import reader finds function-level and relative imports (so the tests above can fail)."""
    path = ROOT / "planners" / "agents" / "agent.py"
    found = imports_of(path)
    assert any(
        _under(m, "planners.search") for m in found
    )  # agent.py imports the search inside a function
    assert "atc_env.separation" in found
    assert graph()["irl.commands.cli"] >= {"irl.commands.options"}
    assert find_cycles({"a.x": {"a.y"}, "a.y": {"a.z"}, "a.z": {"a.x"}}) == [
        "a.x -> a.y -> a.z -> a.x"
    ]
    assert find_cycles({"a": {"a.x"}, "a.x": set()}) == []  # a package and its submodule
    assert find_cycles({"a.x": {"b"}, "b": set()}) == []
