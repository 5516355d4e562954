"""Regenerate the docs' tables and figures from the commands that produce them, so that none goes stale.

A generated block in README.md or docs/*.md sits between two markers:

    <!-- make_docs: adrc-mj table 1 -->
    ```
    $ adrc-mj table 1
    ... the command's standard output ...
    ```
    <!-- /make_docs -->

The script runs the command (bash, in a scratch folder) and rewrites what lies between the markers. A block whose
marker says ``python`` holds a ```python fence, kept as written; the script runs that code and rewrites the output
fence after it (the text after the colon names the block):

    <!-- make_docs python: AM RESO's band -->

Words before the colon mark what a block costs:

* ``slow``: a minute or more (the unbounded omega_o search, a sweep); skipped with ``--skip-slow``;
* ``manual``: run only with ``--manual``: the identification fit (about 10 minutes) and the benchmark timings,
  which move with the machine and its load. Their blocks stay as quoted, with the wall time in the text.

``FIGURES`` below lists the figure commands; they rerun too when no FILE is named (``--no-figures`` skips them,
``--check`` never runs them: a PNG cannot be compared for staleness).

    python scripts/make_docs.py [FILE ...] [--check] [--only REGEX] [--skip-slow] [--manual] [--no-figures]

FILE defaults to README.md and docs/*.md. ``--only`` keeps the blocks (and figures) whose ``FILE: TEXT`` matches
REGEX. ``--check`` writes nothing and exits 1 naming each stale block, with a diff. A command that fails stops
nothing else: its block is left as it was and the script exits 2.

Every command runs in a fresh scratch folder that links the repository's models/ and scripts/ and has its own
empty docs/, so side files (a sweep's rows, a figure) never land in the tree; figure commands get the real docs/.
``adrc-mj`` and ``python`` there are this script's interpreter, whatever PATH says.
"""
from __future__ import annotations

import argparse
import difflib
import os
import re
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FLAGS = {"slow", "manual", "python"}
OPEN = re.compile(r"^<!-- make_docs(?P<flags>(?: [a-z]+)*): (?P<text>.+?) -->$")
CLOSE = "<!-- /make_docs -->"

# (command, files it writes, marks): each runs with the real docs/ in its scratch folder.
FIGURES = [
    ("adrc-mj plot --scenario sim-clean --out docs", ["docs/sim-clean.png"], set()),
    ("adrc-mj plot --scenario sim-noisy --out docs", ["docs/sim-noisy.png"], set()),
    ("adrc-mj plot --scenario mount --out docs", ["docs/mount.png"], set()),
    ("adrc-mj bode --scenario sim-noisy --out docs", ["docs/bode-sim-noisy.png"], set()),
    ("adrc-mj bode --scenario mount --out docs", ["docs/bode-mount.png"], set()),
    ("adrc-mj sweep --scenario sim-noisy --omega-o 10:3000:30:log --seeds 5 --out tradeoff-sim-noisy.jsonl "
     "--no-progress && adrc-mj plot-sweep tradeoff-sim-noisy.jsonl --out docs", ["docs/tradeoff-sim-noisy.png"],
     {"slow"}),
    ("adrc-mj compare --setting sim-noisy --out cmp --json > /dev/null && cp cmp/compare-sim-noisy.png docs/",
     ["docs/compare-sim-noisy.png"], {"slow"}),
    ("adrc-mj track --case zenith-band --figure docs/sky-zenith-band.png --json > /dev/null",
     ["docs/sky-zenith-band.png"], {"slow"}),
    ("python -c \"from adrc_mj.front.video import render_still; render_still('docs/mount_frame.png', t=1.267, "
     "camera='both', size=(1280, 720), quality='high')\"", ["docs/mount_frame.png"], {"slow"}),
]


class DocError(ValueError):
    """A marker that cannot be parsed, named by file and line."""


@dataclass
class Block:
    path: Path
    line: int  # 1-based line of the opening marker
    flags: frozenset
    text: str  # the command, or a python block's name
    start: int  # index of the first line inside the block
    end: int  # index of the closing marker
    code: str | None = None  # a python block's source

    @property
    def label(self) -> str:
        return f"{_rel(self.path)}:{self.line}: {self.text}"


def _rel(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


def parse(path: Path, lines: list[str]) -> list[Block]:
    """The generated blocks of one markdown file (its lines without line ends)."""
    blocks, current, fenced = [], None, False
    for i, line in enumerate(lines):
        if current is None and line.lstrip().startswith("```"):
            fenced = not fenced  # a marker quoted in a code fence (documenting the syntax) is not a block
            continue
        if fenced:
            continue
        m = OPEN.match(line.strip())
        if m:
            if current is not None:
                raise DocError(f"{path}:{i + 1}: a make_docs block opens inside the one opened at line "
                               f"{current.line}")
            flags = frozenset(m["flags"].split())
            if flags - FLAGS:
                raise DocError(f"{path}:{i + 1}: unknown make_docs mark {', '.join(sorted(flags - FLAGS))!r}; "
                               f"known: {', '.join(sorted(FLAGS))}")
            current = Block(path, i + 1, flags, m["text"], i + 1, -1)
        elif line.strip() == CLOSE:
            if current is None:
                raise DocError(f"{path}:{i + 1}: {CLOSE} without a block to close")
            current.end = i
            if "python" in current.flags:
                current.code = _python_source(current, lines[current.start:i])
            blocks.append(current)
            current = None
        elif "make_docs" in line and line.lstrip().startswith("<!--"):
            raise DocError(f"{path}:{i + 1}: not a make_docs marker: {line.strip()!r} (expected "
                           f"'<!-- make_docs[ MARK ...]: TEXT -->' or {CLOSE!r})")
    if current is not None:
        raise DocError(f"{path}:{current.line}: make_docs block never closed ({CLOSE})")
    return blocks


def _python_source(block: Block, inner: list[str]) -> str:
    try:
        first = next(k for k, line in enumerate(inner) if line.strip() == "```python")
        last = next(k for k in range(first + 1, len(inner)) if inner[k].strip() == "```")
    except StopIteration:
        raise DocError(f"{block.path}:{block.line}: a python block needs a ```python fence, closed") from None
    return "\n".join(inner[first + 1:last]) + "\n"


def _scratch_bin(tmp: Path) -> Path:
    """``adrc-mj`` and ``python`` that run this interpreter (a console script on PATH may be another venv's)."""
    bin_dir = tmp / "bin"
    bin_dir.mkdir()
    # Scripts, not symbolic links: a venv's python finds its site-packages only when called by its own path.
    for name, tail in (("adrc-mj", " -m adrc_mj.front.cli"), ("python", ""), ("python3", "")):
        (bin_dir / name).write_text(f'#!/bin/sh\nexec "{sys.executable}"{tail} "$@"\n')
        (bin_dir / name).chmod(0o755)
    return bin_dir


def run(command: str | None, code: str | None, bin_dir: Path, real_docs: bool) -> tuple[int, str, str, float]:
    """Run a shell command or python source in a fresh scratch folder; (returncode, stdout, stderr, seconds)."""
    env = {**os.environ, "PATH": f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}"}
    env.setdefault("MUJOCO_GL", "egl")
    env["COLUMNS"] = "100"  # argparse wraps --help to the terminal's width: fix it, or the block goes stale
    with tempfile.TemporaryDirectory(prefix="make_docs-") as cwd:
        for name in ("models", "scripts") + (("docs",) if real_docs else ()):
            os.symlink(ROOT / name, Path(cwd) / name)
        if not real_docs:
            os.mkdir(Path(cwd) / "docs")
        argv = ["bash", "-c", command] if code is None else [sys.executable, "-"]
        t0 = time.perf_counter()
        proc = subprocess.run(argv, input=code, cwd=cwd, env=env, capture_output=True, text=True)
        return proc.returncode, proc.stdout, proc.stderr, time.perf_counter() - t0


def render(block: Block, out: str) -> list[str]:
    """The block's new inner lines."""
    out = "\n".join(line.rstrip() for line in out.rstrip("\n").split("\n"))  # editors strip trailing blanks
    if block.code is None:
        return ["```", f"$ {block.text}", *out.splitlines(), "```"]
    return ["```python", *block.code.rstrip("\n").splitlines(), "```", "", "```text", *out.splitlines(), "```"]


def selected(label: str, flags, args) -> bool:
    if "manual" in flags and not args.manual:
        return False
    if "slow" in flags and args.skip_slow:
        return False
    return args.only is None or re.search(args.only, label) is not None


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("files", nargs="*", type=Path, help="markdown files (default: README.md and docs/*.md)")
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 if a block is stale")
    parser.add_argument("--only", metavar="REGEX", help="only the blocks and figures whose 'FILE: TEXT' matches")
    parser.add_argument("--skip-slow", action="store_true", help="skip the blocks and figures marked slow")
    parser.add_argument("--manual", action="store_true", help="also run the blocks marked manual")
    parser.add_argument("--no-figures", action="store_true", help="leave the figures in docs/ as they are")
    args = parser.parse_args(argv)

    files = args.files or [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    try:
        parsed = {path: path.read_text().split("\n") for path in files}
        blocks = {path: parse(path, lines) for path, lines in parsed.items()}
    except (OSError, DocError) as err:
        print(f"make_docs: error: {err}", file=sys.stderr)
        return 2

    t_all = time.perf_counter()
    failed, stale = [], []
    with tempfile.TemporaryDirectory(prefix="make_docs-bin-") as tmp:
        bin_dir = _scratch_bin(Path(tmp))
        for path, lines in parsed.items():
            done = []
            for block in blocks[path]:
                if not selected(block.label, block.flags, args):
                    continue
                rc, out, err, secs = run(None if block.code else block.text, block.code, bin_dir, real_docs=False)
                print(f"{secs:7.1f} s  {block.label}", flush=True)
                if rc != 0:
                    failed.append(block.label)
                    print(f"make_docs: error: {block.label} exited {rc}:\n{err[-2000:]}", file=sys.stderr)
                    continue
                inner = render(block, out)
                if inner != lines[block.start:block.end]:
                    stale.append((block, lines[block.start:block.end], inner))
                done.append((block, inner))
            new = list(lines)
            for block, inner in reversed(done):  # from the end, so the earlier blocks' indices stay valid
                new[block.start:block.end] = inner
            if new != lines and not args.check:
                path.write_text("\n".join(new))
        if not (args.files or args.check or args.no_figures):
            for command, outputs, marks in FIGURES:
                label = f"figure: {command}"
                if not selected(label, marks, args):
                    continue
                rc, _, err, secs = run(command, None, bin_dir, real_docs=True)
                print(f"{secs:7.1f} s  {label}", flush=True)
                missing = [o for o in outputs if not (ROOT / o).is_file()]
                if rc != 0 or missing:
                    failed.append(label)
                    wrote = ", wrote no " + ", ".join(missing) if missing else ""
                    print(f"make_docs: error: {label} exited {rc}{wrote}:\n{err[-2000:]}", file=sys.stderr)
    print(f"{time.perf_counter() - t_all:7.1f} s  in all", flush=True)
    if args.check and stale:
        for block, old, new in stale:
            print(f"stale: {block.label}", file=sys.stderr)
            sys.stderr.writelines(line + "\n" for line in difflib.unified_diff(
                old, new, "as written", "as generated", n=0, lineterm=""))
        print(f"make_docs: {len(stale)} stale block(s); run python scripts/make_docs.py to regenerate",
              file=sys.stderr)
    return 2 if failed else 1 if args.check and stale else 0


if __name__ == "__main__":
    sys.exit(main())
