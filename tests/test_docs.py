"""The docs: the README's snippets run, scripts/make_docs.py regenerates and checks its blocks, every relative link
resolves, and the README stays short."""
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = [README, *sorted((ROOT / "docs").glob("*.md"))]
MAKE_DOCS = ROOT / "scripts" / "make_docs.py"

_spec = importlib.util.spec_from_file_location("make_docs", MAKE_DOCS)
make_docs = sys.modules["make_docs"] = importlib.util.module_from_spec(_spec)  # dataclasses look it up there
_spec.loader.exec_module(make_docs)


def fences(text: str, lang: str) -> list[str]:
    """The bodies of the ```lang fences of a markdown text."""
    return re.findall(rf"^```{lang}\n(.*?)^```$", text, flags=re.M | re.S)


README_SNIPPETS = fences(README.read_text(), "python")


def test_readme_has_its_quick_start_snippets():
    # the snippet tests below pass vacuously if the extraction finds nothing
    assert len(README_SNIPPETS) >= 2
    assert any('gym.make("adrc_mj/TelescopeMount-v0"' in s for s in README_SNIPPETS)
    assert any('vectorization_mode="vector_entry_point"' in s for s in README_SNIPPETS)


@pytest.mark.slow
@pytest.mark.parametrize("k", range(len(README_SNIPPETS)))
def test_readme_snippet_runs(k):
    env = {**os.environ, "MUJOCO_GL": "egl"}
    proc = subprocess.run([sys.executable, "-c", README_SNIPPETS[k]], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]


def test_readme_is_short():
    assert len(README.read_text().split()) <= 1600


# -- scripts/make_docs.py ------------------------------------------------------------------------------------

def run_make_docs(*args):
    return subprocess.run([sys.executable, str(MAKE_DOCS), *map(str, args)], capture_output=True, text=True,
                          timeout=300)


DOC = """# A page

<!-- make_docs: adrc-mj table 1 -->
<!-- /make_docs -->

Between the blocks.

<!-- make_docs python: a sum -->
```python
print(6 * 7)
```
<!-- /make_docs -->
"""


@pytest.mark.slow
def test_make_docs_writes_the_blocks_and_check_finds_a_stale_number(tmp_path):
    page = tmp_path / "page.md"
    page.write_text(DOC)
    proc = run_make_docs(page)
    assert proc.returncode == 0, proc.stderr
    text = page.read_text()
    assert "```\n$ adrc-mj table 1\nTable 1: sim-clean" in text
    assert "| eso3 | 490.03 |" in text
    assert "```python\nprint(6 * 7)\n```\n\n```text\n42\n```\n<!-- /make_docs -->" in text
    assert text.startswith("# A page\n") and "\nBetween the blocks.\n" in text  # the prose is kept

    assert run_make_docs(page, "--check").returncode == 0  # regenerating gives the same text

    row = re.search(r"^\| eso3 \| 490\.03 \| .*$", text, flags=re.M)[0]
    page.write_text(text.replace(row, row.replace("59.84", "59.85")))
    stale = page.read_text()
    proc = run_make_docs(page, "--check")
    assert proc.returncode == 1
    assert "stale: " in proc.stderr and ":3: adrc-mj table 1" in proc.stderr and "59.85" in proc.stderr
    assert "a sum" not in proc.stderr  # only the edited block is named
    assert page.read_text() == stale  # --check writes nothing


def test_make_docs_only_and_a_failing_command(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("<!-- make_docs: adrc-mj no-such-command -->\nkept\n<!-- /make_docs -->\n\n" + DOC)
    proc = run_make_docs(page, "--only", "a sum")
    assert proc.returncode == 0, proc.stderr
    text = page.read_text()
    assert "42" in text and "$ adrc-mj table 1" not in text  # --only ran the python block alone
    proc = run_make_docs(page, "--only", "no-such")
    assert proc.returncode == 2 and "no-such-command exited" in proc.stderr
    assert page.read_text() == text  # the failed block is left as it was


def test_make_docs_skips_slow_and_manual_blocks(tmp_path):
    page = tmp_path / "page.md"
    body = ("<!-- make_docs slow: echo slow -->\nquoted\n<!-- /make_docs -->\n"
            "<!-- make_docs manual: echo manual -->\nquoted\n<!-- /make_docs -->\n")
    page.write_text(body)
    assert run_make_docs(page, "--skip-slow").returncode == 0
    assert page.read_text() == body
    assert run_make_docs(page).returncode == 0
    assert "$ echo slow\nslow\n" in page.read_text() and "$ echo manual" not in page.read_text()
    assert run_make_docs(page, "--manual").returncode == 0
    assert "$ echo manual\nmanual\n" in page.read_text()


@pytest.mark.parametrize("text, message", [
    ("<!-- make_docs: echo a -->\n", "never closed"),
    ("<!-- /make_docs -->\n", "without a block"),
    ("<!-- make_docs: echo a -->\n<!-- make_docs: echo b -->\n<!-- /make_docs -->\n", "opens inside"),
    ("<!-- make_docs fast: echo a -->\n<!-- /make_docs -->\n", "unknown make_docs mark 'fast'"),
    ("<!-- make_docs python: no code -->\n<!-- /make_docs -->\n", "needs a ```python fence"),
    ("<!-- make_docs:echo a -->\n", "not a make_docs marker"),
])
def test_make_docs_rejects_a_bad_marker(text, message):
    with pytest.raises(make_docs.DocError, match=re.escape(message)):
        make_docs.parse(Path("page.md"), text.split("\n"))


def test_a_marker_quoted_in_a_code_fence_is_not_a_block():
    text = "```\n<!-- make_docs: echo a -->\n```\n<!-- make_docs: echo b -->\n<!-- /make_docs -->\n"
    assert [b.text for b in make_docs.parse(Path("page.md"), text.split("\n"))] == ["echo b"]


def test_every_figure_command_writes_an_image_the_docs_show():
    shown = {str((doc.parent / target).resolve().relative_to(ROOT)) for doc in DOCS for target, _ in links(doc)}
    for command, outputs, _ in make_docs.FIGURES:
        for out in outputs:
            assert out in shown, f"{out} (from {command}) is in no page"


# -- links ---------------------------------------------------------------------------------------------------

def slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def links(doc: Path) -> list[tuple[str, str]]:
    """(path, anchor) of each relative link or image in a page, code fences and inline code left out."""
    text = re.sub(r"^```.*?^```$", "", doc.read_text(), flags=re.M | re.S)
    text = re.sub(r"`[^`\n]*`", "", text)
    out = []
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if not re.match(r"[a-z]+:", target):
            path, _, anchor = target.partition("#")
            out.append((path, anchor))
    return out


@pytest.mark.parametrize("doc", DOCS, ids=lambda d: d.name)
def test_every_relative_link_resolves(doc):
    for path, anchor in links(doc):
        target = (doc.parent / path).resolve() if path else doc
        assert target.is_file(), f"{doc.name}: {path} does not exist"
        if anchor and target.suffix == ".md":
            headings = re.findall(r"^#+ (.*)$", target.read_text(), flags=re.M)
            assert anchor in {slug(h) for h in headings}, f"{doc.name}: no heading #{anchor} in {path}"
