"""The docs: the generated pages are fresh, links resolve, the snippets run, the documented commands exist, CI runs
the README's command."""

import importlib.util
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TOOL = ROOT / "tools" / "results_doc.py"
PAGES = [ROOT / "README.md", ROOT / "CONTRIBUTING.md", *sorted((ROOT / "docs").glob("*.md")),
         ROOT / "benchmarks" / "README.md", ROOT / "baselines" / "paper_dqn" / "README.md",
         ROOT / "baselines" / "distilled" / "README.md", ROOT / "baselines" / "ippo" / "README.md",
         ROOT / "baselines" / "mappo" / "README.md",
         ROOT / "leaderboard" / "README.md", ROOT / "maps" / "README.md"]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def _tool(*args):
    return subprocess.run([sys.executable, str(TOOL), *map(str, args)], capture_output=True, text=True, cwd=ROOT)


def test_results_page_and_readme_table_are_fresh():
    result = _tool("--check")
    assert result.returncode == 0, f"{result.stderr}run: python tools/results_doc.py (make results)"


def test_the_marl_model_cards_are_fresh():
    result = subprocess.run([sys.executable, str(ROOT / "tools" / "marl_card.py"), "--check"], capture_output=True,
                            text=True, cwd=ROOT)
    assert result.returncode == 0, f"{result.stderr}run: python tools/marl_card.py"


def test_check_fails_on_a_stale_copy_and_writing_restores_it(tmp_path):
    results, readme = tmp_path / "results.md", tmp_path / "README.md"
    shutil.copy(ROOT / "docs" / "results.md", results)
    shutil.copy(ROOT / "README.md", readme)
    assert _tool("--check", "--results", results, "--readme", readme).returncode == 0
    results.write_text(results.read_text().replace("| rollout | 11.4 forks/decision | 0.880 |",
                                                   "| rollout | 11.4 forks/decision | 0.870 |"))
    text = readme.read_text()
    start = text.index("| std | none | 1.000 |")
    readme.write_text(text[:start] + text[text.index("\n", start) + 1:])  # one row of the README's table gone
    stale = _tool("--check", "--results", results, "--readme", readme)
    assert stale.returncode == 1
    assert str(results) in stale.stderr and str(readme) in stale.stderr
    assert _tool("--results", results, "--readme", readme).returncode == 0
    assert results.read_text() == (ROOT / "docs" / "results.md").read_text()
    assert readme.read_text() == (ROOT / "README.md").read_text()


def test_readme_without_the_markers_is_an_error(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text("# No table here\n")
    result = _tool("--check", "--readme", readme)
    assert result.returncode == 2 and "results table" in result.stderr


def _slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(page: Path) -> set[str]:
    """The page's heading anchors; a repeated heading gets -1, -2, ... as on GitHub."""
    text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)
    seen: dict[str, int] = {}
    anchors = set()
    for line in text.splitlines():
        if line.startswith("#"):
            slug = _slug(line.lstrip("#"))
            anchors.add(slug if slug not in seen else f"{slug}-{seen[slug]}")
            seen[slug] = seen.get(slug, 0) + 1
    return anchors


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(page):
    assert page.is_file()
    text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)
    for target in LINK.findall(text):
        if re.match(r"[a-z]+:", target):
            continue  # an absolute URL
        path, _, anchor = target.partition("#")
        resolved = (page.parent / path).resolve() if path else page
        assert resolved.exists(), f"{page.name}: {target}: no such file"
        if anchor:
            assert anchor in _anchors(resolved), f"{page.name}: {target}: no such heading"


def test_readme_is_a_short_users_readme():
    size = len((ROOT / "README.md").read_bytes())
    assert 8_000 < size < 15_000, size


def test_ci_runs_the_readme_test_command_verbatim():
    if not (ROOT / ".ci" / "run").is_file():
        pytest.skip("no .ci/run (an sdist holds no CI script)")
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    command = next(line for line in ci if "python3 -m venv" in line)
    readme = (ROOT / "README.md").read_text()
    assert f"```bash\n{command}\n```" in readme


def test_the_speed_benchmark_times_the_readme_main_job():
    """``benchmarks/sim_speed.py --quickstart`` times the command the README's quickstart runs."""
    spec = importlib.util.spec_from_file_location("sim_speed", ROOT / "benchmarks" / "sim_speed.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    readme = (ROOT / "README.md").read_text()
    assert f".venv/bin/{module.QUICKSTART}\n```" in readme


@pytest.mark.parametrize("page", ["README.md", "docs/environments.md", "docs/simulation.md"])
def test_python_snippets_run(page, tmp_path, monkeypatch):
    """Each page's Python blocks, in order, in one namespace (a later block may use an earlier one's names)."""
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / page).read_text(), flags=re.S)
    assert blocks
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "snippet"}
    for block in blocks:
        exec(compile(block, f"{page} snippet", "exec"), namespace)


# --------------------------------------------------------------------------- command lines in the docs
CLI_PAGES = [ROOT / "README.md", ROOT / "CONTRIBUTING.md", *sorted((ROOT / "docs").glob("*.md")),
             *sorted(ROOT.glob("baselines/*/README.md")), ROOT / "leaderboard" / "README.md",
             ROOT / "benchmarks" / "README.md", ROOT / "maps" / "README.md"]
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)
CODE_SPAN = re.compile(r"(?<!`)`([^`]+?)`(?!`)")
PROGRAM = re.compile(r"(?<![\w.\-\[\"'])(?:warehouse-marl|python3? -m warehouse_marl(?:\.cli)?)(?=\s|$)")
COMMAND_END = re.compile(r"\s(?:#|\||&&|;|2?>|<)(?:\s|$)")


def _code_pieces(text: str) -> list[str]:
    """The lines of a page's code blocks (not Python; ``\\`` continuations joined) and its inline code spans."""
    pieces: list[str] = []

    def block(match: re.Match) -> str:
        if match.group(1) not in ("python", "py", "pycon"):
            pieces.extend(match.group(2).replace("\\\n", " ").splitlines())
        return ""

    for span in CODE_SPAN.findall(FENCE.sub(block, text)):
        if "\n\n" not in span:
            pieces.append(span.replace("\n", " "))
    return pieces


def doc_commands(text: str) -> list[list[str]]:
    """Every ``warehouse-marl ...`` command written in a Markdown page's code, as its arguments.

    A command ends at a shell comment, pipe, ``&&``, ``;`` or redirection. Program output quoted in a block
    (``warehouse-marl submit: rejected: ...``) and placeholders (``warehouse-marl COMMAND``) are left out.
    """
    found = []
    for piece in _code_pieces(text):
        for match in PROGRAM.finditer(piece):
            tail = " " + piece[match.end():]
            end = COMMAND_END.search(tail)
            args = (tail[: end.start()] if end else tail).split()
            if args and not args[0].startswith("-") and not re.fullmatch(r"[a-z][a-z-]*", args[0]):
                continue  # output ("submit:"), a placeholder or a set of commands ("{evaluate, ...}")
            found.append(args)
    return found


def command_problems(args: list[str], parser) -> list[str]:
    """Why a documented command is not one the parser takes: an unknown subcommand, flag or choice; else ``[]``."""
    import argparse

    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices
    target, name = parser, "warehouse-marl"
    if args and not args[0].startswith("-"):
        if args[0] not in commands:
            return [f"no subcommand {args[0]!r}"]
        target, name = commands[args[0]], args[0]
    problems = []
    for i, token in enumerate(args):
        flag = token.strip("[](),.").split("=")[0]
        if not flag.startswith("-") or flag in ("-", "--"):
            continue
        action = target._option_string_actions.get(flag)  # the exact name: an abbreviation is not documented
        if action is None:
            problems.append(f"{name} has no option {flag}")
        elif action.choices and i + 1 < len(args) and "=" not in token:
            value = args[i + 1].strip("[](),.")
            if value.islower() and value not in action.choices:  # NAME, ... and <x> are placeholders
                problems.append(f"{name} {flag}: {value!r} is not one of {sorted(action.choices)}")
    return problems


def test_doc_commands_are_read():
    text = ("```bash\nwarehouse-marl evaluate --scenario all \\\n  --json > a.json  # --nothing\n```\n"
            "Run `warehouse-marl submit --check\nmy.py` or `python -m warehouse_marl bounds --write`; see `pip install "
            "warehouse-marl` and `warehouse-marl COMMAND --help`.\n```\nwarehouse-marl submit: rejected: x.py\n```\n")
    assert doc_commands(text) == [["evaluate", "--scenario", "all", "--json"], ["submit", "--check", "my.py"],
                                  ["bounds", "--write"], []]


def test_a_wrong_doc_command_is_reported():
    from warehouse_marl.cli import build_parser

    parser = build_parser()
    assert command_problems(["evaluate", "--replications", "3", "--json"], parser) == []
    assert command_problems(["evaluate", "--rep", "3"], parser) == ["evaluate has no option --rep"]
    assert command_problems(["evalute"], parser) == ["no subcommand 'evalute'"]
    assert command_problems(["bounds", "--seed-set", "offical"], parser) == [
        "bounds --seed-set: 'offical' is not one of ['dev', 'official']"]
    assert command_problems(["--version"], parser) == ["warehouse-marl has no option --version"]


@pytest.mark.parametrize("page", CLI_PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_documented_commands_exist(page):
    """Each ``warehouse-marl <cmd> --flag`` a page writes: the subcommand exists and takes the flag."""
    from warehouse_marl.cli import build_parser

    parser = build_parser()
    problems = [f"{page.relative_to(ROOT)}: warehouse-marl {' '.join(args)}: {problem}"
                for args in doc_commands(page.read_text()) for problem in command_problems(args, parser)]
    assert problems == []


# --------------------------------------------------------------------------- CONTRIBUTING's layout
LAYOUT_TOOL = ROOT / "tools" / "layout_doc.py"


def _layout(*args):
    return subprocess.run([sys.executable, str(LAYOUT_TOOL), *map(str, args)], capture_output=True, text=True,
                          cwd=ROOT)


def test_contributing_layout_is_fresh():
    result = _layout("--check")
    assert result.returncode == 0, result.stderr


def test_layout_lists_a_new_module_and_check_fails_until_rewritten(tmp_path):
    tree = tmp_path / "repo"
    (tree / "pkg" / "sub").mkdir(parents=True)
    (tree / "pkg" / "__init__.py").write_text('"""The package."""\n')
    (tree / "pkg" / "sub" / "__init__.py").write_text('"""A subpackage: ``x`` and :class:`~pkg.sub.a.A`."""\n')
    (tree / "pkg" / "sub" / "a.py").write_text('"""One line, then\nthe rest. And more."""\n')
    (tree / "notes").mkdir()
    (tree / "notes" / "README.md").write_text("# Notes for people\n\ntext\n")
    (tree / "notes" / "data").mkdir()  # data alone: not listed
    (tree / "notes" / "data" / "x.json").write_text("{}")
    page = tmp_path / "CONTRIBUTING.md"
    spec = importlib.util.spec_from_file_location("layout_doc", LAYOUT_TOOL)  # its markers, not a copy of them
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    page.write_text(f"# C\n\n{tool.START}\n{tool.END}\n\nAfter.\n")
    assert _layout("--check", "--contributing", page, "--root", tree).returncode == 1
    assert _layout("--contributing", page, "--root", tree).returncode == 0
    assert page.read_text() == (
        f"# C\n\n{tool.START}\n\n"
        "- `notes/`: Notes for people\n"
        "- `pkg/`: The package.\n"
        "  - `sub/`: A subpackage: `x` and `A`.\n"
        "    - `a.py`: One line, then the rest.\n"
        f"\n{tool.END}\n\nAfter.\n"
    )
    assert _layout("--check", "--contributing", page, "--root", tree).returncode == 0
    (tree / "pkg" / "b.py").write_text("x = 1\n")
    stale = _layout("--check", "--contributing", page, "--root", tree)
    assert stale.returncode == 1 and "python tools/layout_doc.py" in stale.stderr
    _layout("--contributing", page, "--root", tree)
    assert "  - `b.py`: (no docstring)\n" in page.read_text()


def test_layout_without_markers_is_an_error(tmp_path):
    page = tmp_path / "CONTRIBUTING.md"
    page.write_text("# No layout here\n")
    result = _layout("--check", "--contributing", page)
    assert result.returncode == 2 and "no layout markers" in result.stderr
