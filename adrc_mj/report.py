"""``adrc-mj report``: the whole reproduction as one self-contained HTML page, ``DIR/index.html``.

It holds Tables 1-3 (ours beside the paper's, with the relative differences), Figures 1, 2 and 4 and the Bode
plots, a video of the mount replay, the mount's parameters with their sources and the versions that made it.
Nothing on it comes from the network: the images and the video are base64 ``data:`` URIs, so the one file can
be mailed or archived as it is. The default 10 s video (640x480, H.264) is about 0.5 MB, the page about 3 MB;
``quick`` renders 2 s of video.

Each part is made by the command that makes it alone, so the page shows what they print: the tables are
``adrc-mj table N``'s own text (:func:`adrc_mj.cli.cmd_table`) laid out as columns, the figures ``adrc-mj plot``'s
and :func:`adrc_mj.plots.bode_figure`'s, the video :func:`adrc_mj.video.render_video`'s.
"""
from __future__ import annotations

import argparse
import base64
import contextlib
import datetime
import html
import io
import json
import os
import platform
import re
import shlex
import sys
import tempfile
import time
from importlib.metadata import version
from pathlib import Path

VIDEO_SECONDS = 10.0
QUICK_VIDEO_SECONDS = 2.0
FIGURES = (  # (the plot command's scenario, caption)
    ("sim-clean", "Figure 1: the linear plant without noise (Table 1's omega_o), control error and control signal"),
    ("sim-noisy", "Figure 2: the linear plant with measurement noise (Table 2's omega_o)"),
    ("mount", "Figure 4: the MuJoCo mount (Table 3's omega_o), tracking error, control signal and error spectrum"),
)
BODE = ("sim-noisy", "mount")

_COST_CELL = re.compile(r"(.+?) / (\S+)(?: \((.+)\))?")  # Tables 1-2: "ours [± std] / paper (difference[, sd])"
_NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?")

CSS = """
body { font: 14px/1.45 system-ui, sans-serif; max-width: 1150px; margin: 1.5em auto; padding: 0 1em; color: #222; }
h2 { border-bottom: 1px solid #ccc; margin-top: 2em; }
table { border-collapse: collapse; margin: 0.5em 0 0.3em; font-size: 13px; }
caption { text-align: left; font-weight: 600; padding-bottom: 0.3em; }
th, td { border: 1px solid #ccc; padding: 0.15em 0.45em; vertical-align: top; }
th { background: #f0f0f0; }
td { font-variant-numeric: tabular-nums; }
.diff { color: #666; }
p.note { color: #555; font-size: 12px; margin: 0 0 1.5em; }
figure { margin: 1em 0 2em; }
img, video { max-width: 100%; border: 1px solid #ddd; }
code { background: #f4f4f4; padding: 0 0.2em; }
"""


def _inline(text):
    """Markdown's inline code as HTML, the rest escaped."""
    return re.sub(r"`([^`]+)`", r"<code>\1</code>", html.escape(text, quote=False))


def _blocks(markdown):
    """Markdown text as ``("p", line)`` per line of prose and ``("table", header, rows)`` per table."""
    blocks = []
    for line in markdown.splitlines():
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if blocks and blocks[-1][0] == "table":
                if not set("".join(cells)) <= set("-: "):  # not the separator under the header
                    blocks[-1][2].append(cells)
            else:
                blocks.append(("table", cells, []))
        elif line.strip():
            blocks.append(("p", line.strip()))
    return blocks


def _table(header, rows, caption="", table_id=None):
    diff = {i for i, name in enumerate(header) if name.endswith(" diff")}
    ident = f' id="{table_id}"' if table_id else ""
    caption = f"<caption>{caption}</caption>\n" if caption else ""

    def cells(tag, row):
        return "".join(f'<{tag} class="diff">{_inline(c)}</{tag}>' if i in diff else f"<{tag}>{_inline(c)}</{tag}>"
                       for i, c in enumerate(row))
    body = "".join(f"<tr>{cells('td', row)}</tr>\n" for row in rows)
    return f"<table{ident}>\n{caption}<tr>{cells('th', header)}</tr>\n{body}</table>\n"


def _difference(ours, paper):
    """Relative difference of two printed values, ours counted by its first number (``2.537 (0.523")``); none
    where ours is missing (``-``, an unstable run)."""
    first = _NUMBER.match(ours)
    return f"{100 * (float(first[0]) / float(paper) - 1):+.1f}%" if first else ""


def _columns(header, rows):
    """A table as ``adrc-mj table`` prints it, laid out as the page shows it: a cell ``ours / paper
    (difference)`` (Tables 1-2) as three columns; after a column ``paper X`` that follows ours (Table 3, which
    prints no difference), the relative difference."""
    columns = []
    for i, name in enumerate(header):
        cells = [row[i] for row in rows]
        parts = [_COST_CELL.fullmatch(c) for c in cells]
        if all(parts):
            columns += [[name, *(p[1] for p in parts)], [f"paper {name}", *(p[2] for p in parts)],
                        [f"{name} diff", *(p[3] or "" for p in parts)]]
        elif name.startswith("paper "):
            ours = columns[-1][1:]
            columns += [[name, *cells], [f"{name.split()[1]} diff", *map(_difference, ours, cells)]]
        else:
            columns.append([name, *cells])
    header, *rows = [list(row) for row in zip(*columns)]
    return header, rows


def _quiet(func, **kwargs):
    """What the CLI command ``func`` prints for these arguments (its stdout, captured)."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        func(argparse.Namespace(**kwargs))
    return out.getvalue()


def _paper_table(number):
    """Table ``number`` as ``adrc-mj table N`` prints it: its title the caption, its closing lines notes below."""
    from .cli import cmd_table
    text = _quiet(cmd_table, number=number, tune=False, expected=False, model=None, set=None, seeds=None,
                  json=False)
    blocks = _blocks(text)
    (_, header, rows), = [b for b in blocks if b[0] == "table"]
    caption, *notes = [b[1] for b in blocks if b[0] == "p"]
    # the page splits the CLI's "ours / paper (difference)" cells into columns
    caption = caption.split("; each cell:")[0] + "; diff: the relative difference"
    if number == 3:
        caption += " of the printed values"
    return _table(*_columns(header, rows), _inline(caption), f"table-{number}") + "".join(
        f'<p class="note">{_inline(n)}</p>\n' for n in notes)


def _data_uri(path, mime):
    return f"data:{mime};base64,{base64.b64encode(Path(path).read_bytes()).decode('ascii')}"


def _figure(path, caption, command):
    return (f'<figure><img src="{_data_uri(path, "image/png")}" alt="{html.escape(caption)}">'
            f"<figcaption>{html.escape(caption)} (<code>{html.escape(command)}</code>)</figcaption></figure>\n")


def _video(info, command):
    w, h = info["size"]
    caption = (f"The mount replay with {info['observer']} at omega_o = {info['omega_o']:g} rad/s: {info['frames']} "
               f"frames, {w}x{h} at {info['fps']} fps (real time), H.264; the azimuth motion is shown x"
               f"{info['exaggerate']:g}, in the view only")
    return (f'<figure><video controls loop muted width="{w}" height="{h}" src="{_data_uri(info["path"], "video/mp4")}">'
            f"</video><figcaption>{html.escape(caption)} (<code>{html.escape(command)}</code>)</figcaption>"
            f"</figure>\n")


def _parameters():
    """The unknowns with their bounds, identified values, plausible ranges and reasons, then the hand-estimated
    mount's parameters and sources as ``models/README.md`` tabulates them."""
    from .mount import model_path
    from .scenarios import UNKNOWNS
    fit = json.loads(model_path("identified.json").read_text())
    spread = fit["uncertainty"]
    header = ["unknown", "nominal", "bounds", "identified", "plausible range", "why these bounds"]
    rows = []
    for name, u in UNKNOWNS.items():
        low, high = spread["parameters"].get(name, (None, None))
        rows.append([name, f"{u.nominal:.3g}", f"{u.low:g} to {u.high:g}",
                     f"{fit['unknowns'][name]:.3g}" if name in fit["unknowns"] else "nominal (not fitted)",
                     f"{low:.3g} to {high:.3g}" if low is not None else "", u.reason])
    caption = (f"The parameters the paper does not give (<code>adrc_mj.scenarios.UNKNOWNS</code>), identified by "
               f"<code>adrc-mj identify</code> to Table 3's {', '.join(fit['fit'])} rows and the paper's findings "
               f"(<code>models/identified.json</code>, loss {fit['loss']:.3g}); plausible range: the values of the "
               f"{spread['members']} evaluations within a loss margin of {spread['margin']:.2g} of the best")
    out = [_table(header, rows, caption, "unknowns")]
    readme = model_path("README.md").read_text()
    section = readme.split("\n## Parameters\n", 1)[1].split("\n## ", 1)[0]
    out.append("<p>The hand-estimated mount (<code>models/README.md</code>); the identified values above replace "
               "its inertia split, mode, damping, disturbance, friction scales, timing and kp, kd.</p>\n")
    for block in _blocks(section):
        out.append(_table(block[1], block[2]) if block[0] == "table" else f"<p>{_inline(block[1])}</p>\n")
    return "".join(out)


def _environment(command, started, wall_s):
    import mujoco
    import numpy
    rows = [["adrc-mj", version("adrc-mj")], ["Python", platform.python_version()], ["numpy", numpy.__version__],
            ["MuJoCo", mujoco.__version__], ["platform", platform.platform()],
            ["date", started.isoformat(timespec="seconds")], ["command", command], ["wall time", f"{wall_s:.0f} s"]]
    return _table(["what", "value"], rows, "What made this page", "environment")


def _write_atomic(path, text):
    """``text`` into ``path`` by way of a temporary file beside it: an interrupted run leaves the old file, or
    none, never half of one."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.chmod(tmp, 0o644)  # mkstemp's file is private; the page is for reading
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def build_report(out, quick=False, log=None) -> dict:
    """Write ``out/index.html`` (``out`` is made if missing), with progress lines on ``log`` (default: stderr).
    ``quick``: 2 s of video instead of 10. Returns ``path``, ``bytes`` and ``wall_s``."""
    from .cli import cmd_plot
    from .plots import bode_figure
    from .video import render_video

    folder = Path(out)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"out={str(out)!r} is not allowed: it exists and is not a directory")
    folder.mkdir(parents=True, exist_ok=True)
    seconds = QUICK_VIDEO_SECONDS if quick else VIDEO_SECONDS
    command = shlex.join(["adrc-mj", "report", "--out", str(out), *(["--quick"] if quick else [])])
    started = datetime.datetime.now(datetime.timezone.utc)
    t0 = time.perf_counter()

    def step(what):
        print(f"report: {what} ({time.perf_counter() - t0:.0f} s so far)", file=log or sys.stderr, flush=True)

    tables = []
    for number in (1, 2, 3):
        step(f"Table {number}")
        tables.append(_paper_table(number))
    figures = []
    with tempfile.TemporaryDirectory(prefix="adrc-mj-report-") as tmp:
        for scenario, caption in FIGURES:
            step(f"figure: {scenario}")
            path = _quiet(cmd_plot, scenario=scenario, out=tmp, seed=0, set=None).strip()
            figures.append(_figure(path, caption, f"adrc-mj plot --scenario {scenario}"))
        for scenario in BODE:
            step(f"Bode plot: {scenario}")
            path = os.path.join(tmp, f"bode-{scenario}.png")
            bode_figure(scenario, path)
            figures.append(_figure(path, f"Closed-loop frequency responses, {scenario}",
                                   f"adrc-mj bode --scenario {scenario}"))
        step(f"video, {seconds:g} s")
        info = render_video(os.path.join(tmp, "mount.mp4"), seconds=seconds, progress=True)
        video = _video(info, f"adrc-mj video --seconds {seconds:g}")
    step("parameters and versions")
    page = "".join([
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">\n<title>adrc-mj report</title>\n',
        f"<style>{CSS}</style></head><body>\n",
        "<h1>adrc-mj: ESO architectures in the trajectory-tracking ADR controller</h1>\n",
        "<p>Lakomy, Patelski, Pazderski's comparison of six extended-state observers, reproduced: Tables 1-2 on "
        "the paper's linear plant, Table 3 on a MuJoCo model of the telescope mount.</p>\n",
        '<p><a href="#tables">Tables</a> · <a href="#figures">Figures</a> · <a href="#video">Video</a> · '
        '<a href="#model">Model parameters</a> · <a href="#versions">Environment</a></p>\n',
        '<h2 id="tables">Tables</h2>\n', *tables,
        '<h2 id="figures">Figures</h2>\n', *figures,
        '<h2 id="video">Video</h2>\n', video,
        '<h2 id="model">Model parameters</h2>\n', _parameters(),
        '<h2 id="versions">Environment</h2>\n', _environment(command, started, time.perf_counter() - t0),
        "</body></html>\n"])
    path = folder / "index.html"
    _write_atomic(path, page)
    step(f"wrote {path}")
    return {"path": str(path), "bytes": path.stat().st_size, "wall_s": time.perf_counter() - t0}
