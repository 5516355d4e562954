"""``adrc-mj report``: the whole reproduction as one self-contained HTML page, ``DIR/index.html``.

It holds Tables 1-3 (ours beside the paper's, with the relative differences), Figures 1, 2 and 4 and the Bode
plots, a video of the mount replay, the mount's parameters with their sources and the versions that made it.
Nothing on it comes from the network: the images and the video are base64 ``data:`` URIs, so the one file can
be mailed or archived as it is. The default 10 s video (640x480, H.264) is about 0.5 MB, the page about 3 MB;
``quick`` renders 2 s of video.

Each part is made by the library function that makes it for the command line, so the page shows what the
commands print: the tables are :mod:`adrc_mj.tables`' rows and cells (``adrc-mj table N``'s), each cost cell laid
out as three columns, the figures :func:`adrc_mj.front.plots.paper_figure`'s and
:func:`adrc_mj.front.plots.bode_figure`'s, the video :func:`adrc_mj.front.video.render_video`'s.
"""
from __future__ import annotations

import base64
import datetime
import html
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

from adrc_mj.core.files import atomic_path, check_writable

VIDEO_SECONDS = 10.0
QUICK_VIDEO_SECONDS = 2.0
FIGURES = (  # (the plot command's scenario, caption)
    ("sim-clean", "Figure 1: the linear plant without noise (Table 1's omega_o), control error and control signal"),
    ("sim-noisy", "Figure 2: the linear plant with measurement noise (Table 2's omega_o)"),
    ("mount", "Figure 4: the MuJoCo mount (Table 3's omega_o), tracking error, control signal and error spectrum"),
)
BODE = ("sim-noisy", "mount")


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


def _paper_table(number):
    """Table ``number`` as ``adrc-mj table N`` shows it: its title the caption, each cost cell as three columns
    (ours, the paper's, the difference), its closing lines as notes below."""
    from adrc_mj import tables

    req = tables.request(number)
    done = list(tables.rows(req))
    header = []
    for name, cell in zip(tables.header(req), tables.cells(req, done[0])):
        header += [name, f"paper {name}", f"{name} diff"] if isinstance(cell, tuple) else [name]
    rows = [[part for cell in tables.cells(req, row) for part in (cell if isinstance(cell, tuple) else (cell,))]
            for row in done]
    title, *notes = tables.title(req)
    caption = title.split("; each cell:")[0] + "; diff: the relative difference"
    return _table(header, rows, _inline(caption), f"table-{number}") + "".join(
        f'<p class="note">{_inline(n)}</p>\n' for n in notes + tables.closing(req, done))


def _bench(folder):
    """The bench's tables from ``adrc-mj compare``'s files in ``folder`` (``compare-SETTING.json``), one per
    setting, as the command prints them; ValueError where none is there."""
    from adrc_mj.compare import SETTINGS
    out = []
    for setting in SETTINGS:
        path = Path(folder) / f"compare-{setting}.json"
        if not path.is_file():
            continue
        rows = json.loads(path.read_text())
        body = [[r["observer"], *(f"{r[k]:.4g}" if isinstance(r.get(k), float) and r[k] == r[k] else "-"
                                  for k in ("omega_o", "J_e", "J_u", "J_f", "noise_gain")), r["status"]]
                for r in rows]
        caption = (f"{setting}: every observer tuned to J_e = {rows[0]['target_J_e']:g}; noise gain: RMS torque per "
                   f"RMS encoder noise (N m/rad)") if rows else setting
        out.append(_table(["observer", "omega_o", "J_e", "J_u", "J_f", "noise gain", "status"], body,
                          _inline(caption), f"bench-{setting}"))
    if not out:
        raise ValueError(f"--compare {str(folder)!r} has no compare-SETTING.json: run adrc-mj compare --out there")
    note = _inline("from `adrc-mj compare`; docs/observers.md says what they show")
    return "".join(out) + f'<p class="note">{note}</p>\n'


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
    """The fitted unknowns with their boxes, priors, identified values, posterior ranges and reasons, the held
    ones with theirs, then the hand-estimated mount's parameters and sources as ``models/README.md`` tabulates
    them."""
    from adrc_mj.mount.identify import FIXED, PARAMETERS
    from adrc_mj.mount.params import model_path
    fit = json.loads(model_path("identified.json").read_text())
    ranges = fit["posterior"]["parameters_5_50_95"]
    header = ["unknown", "box", "prior", "identified", "posterior 5-95 %", "why"]
    rows = []
    for name, p in PARAMETERS.items():
        prior = ("the hypothesis's" if name == "mode" else "flat" if p.width is None else
                 f"log-normal, {p.centre:g} x/ e^{p.width:g}" if p.log else f"{p.centre:g} +- {p.width:g}")
        low, _, high = ranges[name]
        rows.append([name, f"{p.low:g} to {p.high:g}", prior, f"{fit['unknowns'][name]:.4g}",
                     f"{low:.3g} to {high:.3g}", p.reason])
    rows += [[name, "held", "", f"{f.value:g}", "", f.reason] for name, f in FIXED.items()]
    post = fit["posterior"]
    caption = (f"The parameters the paper does not give (<code>adrc_mj.mount.identify.PARAMETERS</code> and "
               f"<code>FIXED</code>), identified by <code>adrc-mj identify</code> under {fit['hypothesis']} to "
               f"Table 3's {', '.join(fit['fit'])} rows and the paper's findings (<code>models/identified.json</code>, "
               f"loss {fit['loss']:.3g}); posterior: {post['distinct']} distinct states of {post['proposals']} "
               f"proposals (Metropolis: a random-walk burn-in, then DE-MCz; docs/mount.md)")
    out = [_table(header, rows, caption, "unknowns")]
    readme = model_path("README.md").read_text()
    section = readme.split("\n## Parameters\n", 1)[1].split("\n## ", 1)[0]
    out.append("<p>The hand-estimated mount (<code>models/README.md</code>); the identified values above replace "
               "its inertia split, mode, damping, disturbance, friction level, timing and kp, kd.</p>\n")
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


def _sky(path):
    """The sky's tables from an ``adrc-mj track --json`` file, one per case; ValueError where it is no such file."""
    from adrc_mj.mount.tracking import HEADER, cells
    try:
        rows = json.loads(Path(path).read_text())
        if not isinstance(rows, list) or not rows:
            raise ValueError("not a list of rows")
        cases = list(dict.fromkeys(r["case"] for r in rows))
    except (OSError, ValueError, TypeError, KeyError, UnicodeDecodeError) as err:
        raise ValueError(f"--track {str(path)!r} is no `adrc-mj track --json` file ({err})") from None
    out = []
    for case in cases:
        body = [cells(r) for r in rows if r["case"] == case]
        out.append(_table(list(HEADER), body, _inline(f"{case}, {rows[0]['minutes']:g} min of sky: both axes under "
                                                      f"ADRC"), f"sky-{case}"))
    note = _inline("from `adrc-mj track`; docs/sky.md says what they show")
    return "".join(out) + f'<p class="note">{note}</p>\n'


def build_report(out, quick=False, log=None, progress: bool = True, compare=None, track=None) -> dict:
    """Write ``out/index.html`` (``out`` is made if missing), with progress lines on ``log`` (default: stderr)
    and, with ``progress``, the video's progress bar. ``quick``: 2 s of video instead of 10. ``compare``: a folder
    of ``adrc-mj compare`` files, whose tables get a section of their own; ``track``: an ``adrc-mj track --json``
    file, the same for the sky. Returns ``path``, ``bytes`` and ``wall_s``."""
    from adrc_mj.front.plots import bode_figure, paper_figure
    from adrc_mj.front.video import render_video

    folder = Path(out)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"out={str(out)!r} is not allowed: it exists and is not a directory")
    check_writable(folder)  # before the minute of work, not after it
    bench = _bench(compare) if compare is not None else ""
    sky = _sky(track) if track is not None else ""
    seconds = QUICK_VIDEO_SECONDS if quick else VIDEO_SECONDS
    command = shlex.join(["adrc-mj", "report", "--out", str(out), *(["--quick"] if quick else []),
                          *(["--compare", str(compare)] if compare is not None else []),
                          *(["--track", str(track)] if track is not None else [])])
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
            path = paper_figure(scenario, tmp)
            figures.append(_figure(path, caption, f"adrc-mj plot --scenario {scenario}"))
        for scenario in BODE:
            step(f"Bode plot: {scenario}")
            path = os.path.join(tmp, f"bode-{scenario}.png")
            bode_figure(scenario, path)
            figures.append(_figure(path, f"Closed-loop frequency responses, {scenario}",
                                   f"adrc-mj bode --scenario {scenario}"))
        step(f"video, {seconds:g} s")
        info = render_video(os.path.join(tmp, "mount.mp4"), seconds=seconds, progress=progress)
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
        *(['<h2 id="bench">The bench: every observer at equal tracking</h2>\n', bench] if bench else []),
        *(['<h2 id="sky">The mount on the sky</h2>\n', sky] if sky else []),
        '<h2 id="figures">Figures</h2>\n', *figures,
        '<h2 id="video">Video</h2>\n', video,
        '<h2 id="model">Model parameters</h2>\n', _parameters(),
        '<h2 id="versions">Environment</h2>\n', _environment(command, started, time.perf_counter() - t0),
        "</body></html>\n"])
    path = folder / "index.html"
    with atomic_path(path) as part:
        part.write_text(page, encoding="utf-8")
    step(f"wrote {path}")
    return {"path": str(path), "bytes": path.stat().st_size, "wall_s": time.perf_counter() - t0}
