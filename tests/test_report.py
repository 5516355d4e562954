"""``adrc-mj report``: the page, loaded in headless Chromium, holds what the table command prints, its figures and
its video, loads nothing from the network and logs no error; an interrupted write leaves the old page.

The browser tests need the ``playwright`` Python package (its driver only: Debian's chromium is the browser, no
``playwright install``) and ``/usr/bin/chromium``; they are skipped without them.
``ADRC_MJ_REPORT_PNG=docs/report.png pytest tests/test_report.py`` also saves the screenshot there.
"""
import io
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
from importlib.metadata import version

import numpy as np
import pytest

from adrc_mj.core.files import atomic_path
from adrc_mj.front.report import QUICK_VIDEO_SECONDS, build_report

pytestmark = pytest.mark.slow  # end to end: a whole report, in a browser

CHROMIUM = shutil.which("chromium")
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync"]
NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?")
# an attribute, CSS url() or @import that would load from a host: http://, https:// or protocol-relative //
NETWORK = re.compile(r"""(?:\b(?:src|href|poster|srcset|action|data)\s*=\s*["']?|url\(\s*["']?|@import\s+["']?)"""
                     r"""\s*(?:https?:)?//""", re.IGNORECASE)


def cli(*argv):
    return subprocess.run([sys.executable, "-m", "adrc_mj.front.cli", *argv], capture_output=True, text=True,
                          timeout=600)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    proc = cli("report", "--out", str(out), "--quick")
    assert proc.returncode == 0, proc.stderr
    return out, proc.stderr


@pytest.fixture(scope="module")
def page(report):
    sync_api = pytest.importorskip("playwright.sync_api", reason="the browser tests drive Chromium through the "
                                   "playwright package: pip install playwright")
    if CHROMIUM is None:
        pytest.skip("chromium is not installed (Debian: apt-get install chromium)")
    events, requests = [], []
    with sync_api.sync_playwright() as pw, tempfile.TemporaryDirectory() as profile:
        browser = pw.chromium.launch_persistent_context(profile, executable_path=CHROMIUM, headless=True,
                                                        args=FLAGS, viewport={"width": 1200, "height": 1800})
        try:
            tab = browser.new_page()
            tab.on("console", lambda m: m.type == "error" and events.append(f"console error: {m.text}"))
            tab.on("pageerror", lambda err: events.append(f"page error: {err}"))
            tab.on("requestfailed", lambda r: events.append(f"failed request: {r.url}"))
            tab.on("request", lambda r: requests.append(r.url))
            tab.goto((report[0] / "index.html").as_uri(), wait_until="load")
            tab.wait_for_function("document.querySelector('video').readyState >= 2", timeout=20_000)
            yield tab, events, requests
        finally:
            browser.close()


def cli_table(number):
    """``adrc-mj table N``'s title line, header and rows."""
    proc = cli("table", str(number))
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    rows = [[c.strip() for c in line.strip().strip("|").split("|")] for line in lines if line.startswith("| ")]
    return lines[0], rows[0], rows[1:]


def dom_table(tab, table_id):
    return tab.eval_on_selector(f"#{table_id}", "t => ({caption: t.caption ? t.caption.textContent : '', "
                                "rows: [...t.rows].map(r => [...r.cells].map(c => c.textContent))})")


def test_page_loads_without_errors_or_network(page):
    tab, events, requests = page
    assert events == []
    assert [u for u in requests if not u.startswith(("file:", "data:"))] == []
    links = tab.eval_on_selector_all("[src], [href], [poster], [srcset]", "els => els.map(e => "
                                     "e.getAttribute('src') ?? e.getAttribute('href') ?? e.getAttribute('poster') "
                                     "?? e.getAttribute('srcset'))")
    assert links and [u for u in links if not u.startswith(("data:", "#"))] == []


def test_html_references_no_network_resource_and_leaves_only_the_page(report):
    out, stderr = report
    text = (out / "index.html").read_text()
    assert NETWORK.findall(text) == []
    assert os.listdir(out) == ["index.html"]  # the PNGs and the MP4 went into a temporary folder
    assert (out / "index.html").stat().st_size < 6e6
    for step in ("Table 1", "Table 2", "Table 3", "figure: mount", "video", "wrote"):
        assert f"report: {step}" in stderr


@pytest.mark.parametrize("number", [1, 2, 3])
def test_tables_hold_what_the_table_command_prints(page, number):
    title, header, rows = cli_table(number)
    table = dom_table(page[0], f"table-{number}")
    dom_header, *dom_rows = table["rows"]
    assert table["caption"] == title.split("; each cell:")[0] + "; diff: the relative difference"
    costs = [name for name, cell in zip(header, rows[0]) if " / " in cell]
    assert costs and dom_header == [h for name in header
                                    for h in ((name, f"paper {name}", f"{name} diff") if name in costs else (name,))]
    assert len(dom_rows) == len(rows) == 6
    for ours, shown in zip(rows, dom_rows):  # every number, in the CLI's order: ours, std, paper, diff, sd
        assert NUMBER.findall(" ".join(shown)) == NUMBER.findall(" ".join(ours))
        for name in costs:  # and each difference is ours against the paper's, to the shown digits of ours
            d = dom_header.index(f"{name} diff")
            shown_mine = NUMBER.match(shown[d - 2])[0]
            mine, paper = float(shown_mine), float(shown[d - 1])
            digits = len(shown_mine.split(".")[1]) if "." in shown_mine else 0
            slack = 100 * 0.5 * 10.0**-digits / paper + 0.05  # ours rounded for display, the difference to 0.1 %
            assert abs(float(shown[d].split(",")[0].rstrip("%")) - 100 * (mine / paper - 1)) <= slack


def test_figures_and_video_are_embedded_and_decode(page):
    tab = page[0]
    images = tab.eval_on_selector_all("figure img", "els => els.map(e => [e.currentSrc.slice(0, 22), "
                                      "e.naturalWidth, e.closest('figure').textContent])")
    assert len(images) == 5
    assert all(src == "data:image/png;base64," and width > 500 for src, width, _ in images)
    captions = " ".join(text for *_, text in images)
    for figure in ("Figure 1", "Figure 2", "Figure 4", "Closed-loop frequency responses, sim-noisy",
                   "Closed-loop frequency responses, mount"):
        assert figure in captions
    src, duration, width = tab.eval_on_selector("video", "v => [v.currentSrc.slice(0, 22), v.duration, "
                                                "v.videoWidth]")
    assert src == "data:video/mp4;base64,"
    assert duration == pytest.approx(QUICK_VIDEO_SECONDS, abs=0.05) and width == 640


def test_parameters_and_versions(page):
    import mujoco

    from adrc_mj.mount.params import model_path
    from adrc_mj.mount.identify import FIXED, PARAMETERS
    tab = page[0]
    header, *rows = dom_table(tab, "unknowns")["rows"]
    fit = json.loads(model_path("identified.json").read_text())["unknowns"]
    column = {name: header.index(name) for name in ("identified", "box", "why")}
    assert [r[0] for r in rows] == list(PARAMETERS) + list(FIXED)
    for row, (name, u) in zip(rows, PARAMETERS.items()):
        assert float(row[column["identified"]]) == pytest.approx(fit[name], rel=1e-3)  # four digits
        assert row[column["box"]] == f"{u.low:g} to {u.high:g}" and row[column["why"]] == u.reason
    for row, (name, f) in zip(rows[len(PARAMETERS):], FIXED.items()):
        assert float(row[column["identified"]]) == f.value == fit[name] and row[column["why"]] == f.reason
    assert "Azimuth rotor inertia J1" in tab.inner_text("#model ~ table:not(#unknowns)")
    env = dict(dom_table(tab, "environment")["rows"][1:])
    assert env["adrc-mj"] == version("adrc-mj") and env["Python"] == platform.python_version()
    assert env["numpy"] == np.__version__ and env["MuJoCo"] == mujoco.__version__
    assert env["command"].startswith("adrc-mj report --out ") and env["command"].endswith(" --quick")
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00", env["date"])


def test_screenshot_is_not_blank(page):
    from PIL import Image
    png = page[0].screenshot()
    pixels = np.asarray(Image.open(io.BytesIO(png)).convert("L"), dtype=float)
    assert pixels.shape == (1800, 1200) and pixels.std() > 20
    if os.environ.get("ADRC_MJ_REPORT_PNG"):
        with open(os.environ["ADRC_MJ_REPORT_PNG"], "wb") as fh:
            fh.write(png)


def test_out_that_is_a_file_is_refused_by_name(tmp_path):
    path = tmp_path / "taken"
    path.write_text("x")
    with pytest.raises(ValueError, match=re.escape(repr(str(path)))):
        build_report(path)


def test_interrupted_write_keeps_the_old_page(tmp_path, monkeypatch):
    page = tmp_path / "index.html"
    page.write_text("old")

    def interrupted(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", interrupted)
    with pytest.raises(KeyboardInterrupt), atomic_path(page) as part:
        part.write_text("new " * 1000)
    assert page.read_text() == "old" and os.listdir(tmp_path) == ["index.html"]
    monkeypatch.undo()
    with atomic_path(page) as part:
        part.write_text("new")
    assert page.read_text() == "new" and oct(page.stat().st_mode & 0o777) == oct(0o644)
