"""The docs: the generated results page is fresh, links resolve, the snippets run, CI runs the README's command."""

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
         ROOT / "baselines" / "distilled" / "README.md",
         ROOT / "leaderboard" / "README.md", ROOT / "maps" / "README.md"]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def _tool(*args):
    return subprocess.run([sys.executable, str(TOOL), *map(str, args)], capture_output=True, text=True, cwd=ROOT)


def test_results_page_and_readme_table_are_fresh():
    result = _tool("--check")
    assert result.returncode == 0, f"{result.stderr}run: python tools/results_doc.py (make results)"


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
    command = next(line for line in ci if line.startswith("python3 -m venv"))
    readme = (ROOT / "README.md").read_text()
    assert f"```bash\n{command}\n```" in readme


@pytest.mark.parametrize("page", ["README.md", "docs/environments.md", "docs/simulation.md"])
def test_python_snippets_run(page, tmp_path, monkeypatch):
    """Each page's Python blocks, in order, in one namespace (a later block may use an earlier one's names)."""
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / page).read_text(), flags=re.S)
    assert blocks
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "snippet"}
    for block in blocks:
        exec(compile(block, f"{page} snippet", "exec"), namespace)
