"""Inputs that hurt (issue 11, section 3): each is a clear error naming the value and what is allowed, or a
bounded run that can be resumed; none may run into the OOM killer, hang or leave a traceback."""
import fcntl
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from adrc_mj.front.cli import main
from adrc_mj.mount.params import MountParams
from adrc_mj.scenarios import get_scenario
from adrc_mj.front.sweep import CutRowWarning, export, grid, parse_omegas, read_rows, sweep
from adrc_mj.core.validation import check, check_budget, check_number, check_seed, check_seeds, check_time

SHORT = {"T": "8"}  # past the reference step at 7.5 s: every cost is positive


# ---------------------------------------------------------------------------------------------- the helpers


def test_check_number_refuses_bools_strings_and_out_of_range_values():
    assert check_number("omega_o", np.float64(3.0), 0, strict=True) == 3.0
    assert check_number("bits", 5.0, 1, integer=True) == 5 and isinstance(check_number("n", 5.0, integer=True), int)
    for value, why in ((True, "omega_o=True is not allowed: it must be a finite number > 0, not a bool"),
                       ("10", "omega_o='10' is not allowed: .* not a str"), (None, "not a NoneType"),
                       (0.0, "omega_o=0.0 is not allowed: it must be a finite number > 0"), (math.nan, "nan"),
                       (math.inf, "inf")):
        with pytest.raises(ValueError, match=why):
            check_number("omega_o", value, 0, strict=True)
    assert check_number("tau_max", math.inf, 0, strict=True, allow_inf=True) == math.inf


def test_dataclass_fields_refuse_bools_but_take_numeric_strings():
    from adrc_mj.core.controller import Controller
    with pytest.raises(ValueError, match="Controller.kp=True is not allowed: .* not a bool"):
        Controller(kp=True)
    assert Controller(kp="4").kp == 4.0  # what the command line gives
    with pytest.raises(ValueError, match="MountParams.torque_limit='x' is not allowed: it must be a number"):
        MountParams(torque_limit="x")

    class Box:
        pass
    box = Box()
    box.n = "7"
    check(box, "n", 1, integer=True)
    assert box.n == 7


@pytest.mark.parametrize("bad, why", [(1.5, "seed=1.5 is not allowed: it must be an integer >= 0, not a float"),
                                      (1.0, "not a float"), (None, "not a NoneType"), (True, "not a bool"),
                                      ("3", "not a str"), (-1, "seed=-1 is not allowed")])
def test_check_seed(bad, why):
    with pytest.raises(ValueError, match=why):
        check_seed(bad)


def test_check_seeds_bounds_the_count_before_reading_it(monkeypatch):
    assert check_seeds(range(3)) == (0, 1, 2) and check_seeds(np.arange(2)) == (0, 1)
    assert check_seeds(iter([4, 5])) == (4, 5)
    start = time.perf_counter()
    with pytest.raises(ValueError, match=r"seeds: 1,000,000,000,000 seeds are not allowed: at most 1,000 .*"
                                         r"ADRC_MJ_MAX_SEEDS"):
        check_seeds(range(10**12))
    with pytest.raises(ValueError, match="1,001 or more seeds"):
        check_seeds(iter(range(10**12)))  # an iterator is read no further than one past the limit
    assert time.perf_counter() - start < 1.0
    with pytest.raises(ValueError, match=r"seeds\[1\]=1.5 is not allowed"):
        check_seeds([0, 1.5])
    for bad in (None, 5, "012"):
        with pytest.raises(ValueError, match="a sequence of integer seeds"):
            check_seeds(bad)
    with pytest.raises(ValueError, match="empty"):
        check_seeds([])
    monkeypatch.setenv("ADRC_MJ_MAX_SEEDS", "2000")
    assert len(check_seeds(range(1500))) == 1500


def test_check_budget_and_check_time_name_the_request_the_estimate_and_the_limit(monkeypatch):
    assert check_budget("small", 1000, 8) == 8000
    with pytest.raises(ValueError, match=r"T=1e9 is not allowed: it needs about 72.8 TiB of memory "
                                         r"\(10,000,000,000,000 x 8 bytes\), more than the limit of 4 GiB; set "
                                         r"ADRC_MJ_MAX_MEMORY"):
        check_budget("T=1e9", 10**13, 8)
    with pytest.raises(ValueError, match="limit of 1 KiB"):
        check_budget("x", 200, 8, limit=1024)
    monkeypatch.setenv("ADRC_MJ_MAX_MEMORY", "100T")
    assert check_budget("T=1e9", 10**13, 8) == 8e13
    monkeypatch.setenv("ADRC_MJ_MAX_MEMORY", "lots")
    with pytest.raises(ValueError, match="ADRC_MJ_MAX_MEMORY='lots' is not allowed: it must be a number > 0"):
        check_budget("x", 1, 1)
    with pytest.raises(ValueError, match=r"run is not allowed: it would take at least about 11.6 days .* limit of "
                                         r"1 h; set ADRC_MJ_MAX_SECONDS"):
        check_time("run", 10**6, 1.0)
    monkeypatch.setenv("ADRC_MJ_MAX_SECONDS", "2e6")
    assert check_time("run", 10**6, 1.0) == 1e6


# ---------------------------------------------------------------------------------------------- API types


def test_scenario_and_override_types():
    with pytest.raises(ValueError, match=r"scenario=None is not allowed: a scenario name \(sim-clean"):
        get_scenario(None)
    with pytest.raises(ValueError, match=r"overrides=\['T=1'\] is not allowed: a dict of dotted keys"):
        get_scenario("sim-clean", ["T=1"])
    with pytest.raises(ValueError, match="override T=True: expected a number, not a bool"):
        get_scenario("sim-clean", {"T": True})
    with pytest.raises(ValueError, match="override mount.torque_limit='x': expected a number"):
        get_scenario("mount", {"mount.torque_limit": "x"})
    off = get_scenario("mount", {"controller.friction_model.enabled": "off"})
    assert off.controller.friction_model.enabled is False


def test_grid_checks_every_axis_type():
    with pytest.raises(ValueError, match=r"seed=1.5 is not allowed: it must be an integer >= 0"):
        grid("sim-clean", ["eso3"], [10.0], [1.5])
    with pytest.raises(ValueError, match="seed=None"):
        grid("sim-clean", ["eso3"], [10.0], [None])
    with pytest.raises(ValueError, match="omega_o=True is not allowed"):
        grid("sim-clean", ["eso3"], [True], [0])
    with pytest.raises(ValueError, match="observers='eso3' is not allowed: a list"):
        grid("sim-clean", "eso3", [10.0], [0])
    with pytest.raises(ValueError, match="seeds=None is not allowed"):
        grid("sim-clean", ["eso3"], [10.0], None)
    with pytest.raises(ValueError, match=r"overrides=\['T=1'\] is not allowed"):
        grid("sim-clean", ["eso3"], [10.0], [0], ["T=1"])
    with pytest.raises(ValueError, match="T=True: expected a number, not a bool"):
        grid("sim-clean", ["eso3"], [10.0], [0], {"T": [True, "4"]})


def test_grids_beyond_the_memory_limit_are_refused_before_they_are_built():
    start = time.perf_counter()
    with pytest.raises(ValueError, match=r"the sweep grid of 6 observers x 1 omega_o x 100,000,000 seeds x 1 "
                                         r"override sets \(600,000,000 runs\) is not allowed: .* ADRC_MJ_MAX_MEMORY"):
        grid("sim-noisy", ["eso3", "eso5", "reso", "am-eso3", "am-eso5", "am-reso"], [80.0], range(10**8))
    with pytest.raises(ValueError, match=r"--omega-o '1:10:1000000000' \(1,000,000,000 values"):
        parse_omegas("1:10:1000000000")
    assert time.perf_counter() - start < 1.0
    assert len(grid("sim-noisy", ["eso3"], [80.0], range(100_000))) == 100_000  # big, but bounded: allowed


# ---------------------------------------------------------------------------------------------- sweep runs


def test_a_grid_point_that_raises_is_a_row_and_the_sweep_completes(tmp_path):
    out = tmp_path / "s.jsonl"
    runs = grid("sim-clean", ["eso3"], [100.0, 1e8], [0], {"T": "8", "controller.tau_max": ["1", "inf"]})
    with np.errstate(all="ignore"):
        assert sweep(runs, out, n_jobs=1, progress=False) == {"done": 4, "skipped": 0}
    rows = {(r["omega_o"], r["overrides"]["controller.tau_max"]): r for r in read_rows(out)}
    assert rows[(100.0, math.inf)]["status"] == "ok"
    assert rows[(100.0, 1)]["status"] == "error"
    assert rows[(100.0, 1)]["error"].startswith("|tau| reaches") and "controller.tau_max=1" in rows[(100.0, 1)]["error"]
    # at 1e8 rad/s the poles, rounded, are not all stable on some CPUs (LAPACK's rounding); where they are, the
    # cost grid that resolves them (~1e8 sub-steps a second) is refused before it is allocated
    bad = rows[(1e8, math.inf)]
    assert (bad["status"] == "unstable" and bad["error"].startswith("closed loop with eso3 is unstable")) or (
        bad["status"] == "error" and re.match(r"the cost grid of [\d,]+ sub-steps .* is not allowed: it needs about",
                                              bad["error"])), bad
    with pytest.raises(ValueError, match=r"omega_o=1000000000000.0 is not allowed: .* <= 100,000,000"):
        grid("sim-clean", ["eso3"], [1e12], [0])  # omega_o^n overflows beyond
    assert sweep(runs, out, n_jobs=1, progress=False) == {"done": 0, "skipped": 4}  # the rerun does not abort


def test_a_mount_run_that_raises_is_a_row_and_its_batch_completes(tmp_path):
    out = tmp_path / "m.jsonl"
    runs = grid("mount", ["eso3", "eso13"], [140.0], [0], {"T": "0.5", "t_from": "0"})
    assert sweep(runs, out, progress=False) == {"done": 2, "skipped": 0}
    rows = {r["observer"]: r for r in read_rows(out)}
    assert rows["eso3"]["status"] == "ok" and rows["eso3"]["wall_s"] > 0  # replayed although its batch-mate cannot
    assert rows["eso13"]["status"] == "error" and rows["eso13"]["wall_s"] == 0  # be built, and never ran
    assert rows["eso13"]["error"].startswith("observer eso13 at omega_o=140 cannot be represented")


def test_two_sweeps_on_one_file_the_second_is_refused(tmp_path):
    out = tmp_path / "s.jsonl"
    runs = grid("sim-clean", ["eso3"], [100.0], [0], SHORT)
    with open(out, "ab") as other:  # what a running sweep holds
        fcntl.flock(other, fcntl.LOCK_EX)
        with pytest.raises(OSError, match=r"s.jsonl' is being written by another sweep"):
            sweep(runs, out, n_jobs=1, progress=False)
    assert out.read_bytes() == b""
    assert sweep(runs, out, n_jobs=1, progress=False)["done"] == 1  # the lock goes with its holder


def test_sweep_files_that_are_no_sweep_file_are_clear_errors(tmp_path):
    runs = grid("sim-clean", ["eso3"], [100.0], [0], SHORT)
    start = time.perf_counter()
    with pytest.raises(OSError, match="'/dev/full' is not a regular file"):  # reading it would never end
        sweep(runs, "/dev/full", progress=False)
    assert time.perf_counter() - start < 5.0
    with pytest.raises(OSError, match=r"is a folder, not a sweep file: give a file name, e.g\. .*sweep.jsonl"):
        sweep(runs, tmp_path, progress=False)
    (tmp_path / "file").write_text("")
    with pytest.raises(OSError, match=r"cannot use .*file/s.jsonl' as a sweep file: Not a directory"):
        sweep(runs, tmp_path / "file" / "s.jsonl", progress=False)  # a file where a folder must be
    binary = tmp_path / "b.jsonl"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe" * 10 + b"\n")
    with pytest.raises(ValueError, match=r"b.jsonl: line 1 is not JSON: not a sweep file\?"):
        sweep(runs, binary, progress=False)
    long = tmp_path / "long.jsonl"
    long.write_bytes(b"x" * (2**20 + 10))
    with pytest.raises(ValueError, match="long.jsonl: line 1 is longer than 1 MiB"):
        read_rows(long)
    foreign = tmp_path / "f.jsonl"
    for row, why in (({"scenario": "sim-clean", "observer": "eso3", "omega_o": "fast", "seed": 0},
                      "omega_o='fast', expected a number > 0"),
                     ({"scenario": "sim-clean", "observer": "eso3", "omega_o": 80, "seed": 1.5},
                      "seed=1.5, expected an integer >= 0"),
                     ({"scenario": "sim-clean", "observer": "eso3", "omega_o": 80, "seed": 0, "J_u": "big"},
                      "J_u='big', expected a number or null"),
                     ([1, 2], "not a JSON object")):
        foreign.write_text(json.dumps(row) + "\n")
        with pytest.raises(ValueError, match=f"f.jsonl: line 1 is not a sweep row \\({why}"):
            read_rows(foreign)
    assert foreign.read_text() == json.dumps(row) + "\n"  # an error does not touch the file


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_folder_is_a_clear_error(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        with pytest.raises(OSError, match="cannot write the sweep file .*ro/s.jsonl': Permission denied"):
            sweep(grid("sim-clean", ["eso3"], [100.0], [0], SHORT), folder / "s.jsonl", progress=False)
    finally:
        folder.chmod(0o700)


def _limited(argv, size):
    """The CLI in a process whose files cannot grow past ``size`` bytes: a disk that fills up."""
    code = ("import resource, signal, sys; signal.signal(signal.SIGXFSZ, signal.SIG_IGN); "
            f"resource.setrlimit(resource.RLIMIT_FSIZE, ({size}, {size})); "
            f"from adrc_mj.front.cli import main; sys.exit(main({argv!r}))")
    return subprocess.run([sys.executable, "-W", "ignore", "-c", code], capture_output=True, text=True, timeout=120)


def test_a_full_disk_is_a_clear_error_and_the_sweep_resumes(tmp_path):
    out = tmp_path / "s.jsonl"
    argv = ["sweep", "--scenario", "sim-clean", "--observer", "eso3", "--omega-o", "50:500:6", "--set", "T=4",
            "--out", str(out), "--no-progress", "--jobs", "1"]
    res = _limited(argv, 1000)  # room for two or three rows
    assert res.returncode == 1, res.stderr
    assert f"adrc-mj: error: cannot write to the sweep file {str(out)!r}: File too large" in res.stderr
    assert "Traceback" not in res.stderr and "the same command resumes" in res.stderr
    kept = len(read_rows(out, repair=True))  # the row cut short by the full disk is dropped
    assert 1 <= kept < 6
    assert main(argv) == 0 and len(read_rows(out)) == 6


def test_export_to_a_full_disk_or_a_folder_is_a_clear_error_and_keeps_the_old_export(tmp_path, capsys, monkeypatch):
    import csv

    out = tmp_path / "s.jsonl"
    sweep(grid("sim-clean", ["eso3"], [100.0, 200.0], [0], SHORT), out, n_jobs=1, progress=False)
    old = tmp_path / "old.csv"
    export(read_rows(out), old)
    before = old.read_bytes()

    def full(self, rows):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(csv.DictWriter, "writerows", full)
    with pytest.raises(OSError, match=r"cannot write the export .*old.csv': No space left on device"):
        export(read_rows(out), old)
    assert main(["export", str(out), "--out", str(old)]) == 1
    assert "No space left on device" in capsys.readouterr().err
    assert old.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["old.csv", "s.jsonl"]
    monkeypatch.undo()
    device = tmp_path / "full.csv"
    device.symlink_to("/dev/full")
    assert main(["export", str(out), "--out", str(device)]) == 1
    assert "full.csv' exists and is not a regular file" in capsys.readouterr().err
    (tmp_path / "d.csv").mkdir()
    assert main(["export", str(out), "--out", str(tmp_path / "d.csv")]) == 1
    assert "d.csv': that is a folder" in capsys.readouterr().err


def test_readers_skip_a_cut_last_line_and_leave_the_file_alone(tmp_path, capsys):
    out = tmp_path / "s.jsonl"
    sweep(grid("sim-clean", ["eso3"], [100.0, 200.0], [0], SHORT), out, n_jobs=1, progress=False)
    cut = out.read_bytes() + b'{"scenario": "sim-clean", "obs'  # a sweep writing its next row right now
    out.write_bytes(cut)
    with pytest.warns(CutRowWarning, match="line 3 is cut short"):
        assert len(read_rows(out)) == 2
    assert main(["export", str(out), "--out", str(tmp_path / "s.csv")]) == 0
    assert "adrc-mj: warning: " in (err := capsys.readouterr().err) and "line 3 is cut short" in err
    assert len((tmp_path / "s.csv").read_text().splitlines()) == 3
    assert main(["plot-sweep", str(out), "--out", str(tmp_path)]) == 0
    assert out.read_bytes() == cut  # only the sweep that owns the file repairs it
    assert len(read_rows(out, repair=True)) == 2 and out.read_bytes() == cut[:cut.rindex(b"\n") + 1]
    whole = out.read_bytes()[:-1]  # a whole last row whose newline is not written yet
    out.write_bytes(whole)
    assert len(read_rows(out)) == 2 and out.read_bytes() == whole


def _children(pid: int) -> set[int]:
    """The processes whose parent is ``pid`` (from /proc)."""
    kids = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            if int(stat.read_text().rsplit(")", 1)[1].split()[1]) == pid:
                kids.add(int(stat.parent.name))
        except (OSError, ValueError, IndexError):
            pass
    return kids


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f"/proc/{pid}/stat").exists() and " Z " not in Path(f"/proc/{pid}/stat").read_text()


@pytest.mark.slow
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_ctrl_c_or_sigterm_stops_a_sweep_at_once_keeps_its_rows_and_its_workers(tmp_path, sig, code):
    out = tmp_path / "s.jsonl"
    proc = subprocess.Popen([sys.executable, "-W", "ignore", "-m", "adrc_mj.front.cli", "sweep", "--scenario",
                             "sim-noisy", "--omega-o", "10:1000:300:log", "--seeds", "3", "--out", str(out),
                             "--no-progress", "--jobs", "2"], stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while (not out.exists() or out.stat().st_size < 2000) and time.monotonic() < deadline:
            time.sleep(0.1)
        workers = _children(proc.pid)
        proc.send_signal(sig)  # to the sweep alone (a terminal's Ctrl-C would reach its workers too)
        _, err = proc.communicate(timeout=20)
    finally:
        proc.kill()
    assert proc.returncode == code and "interrupted; every finished run is in" in err and "Traceback" not in err
    assert 0 < len(read_rows(out, repair=True)) < 900
    time.sleep(1)
    assert workers and [w for w in workers if _alive(w)] == []


@pytest.mark.slow
def test_ctrl_c_at_the_terminal_stops_a_dask_sweep_without_a_trace(tmp_path):
    pytest.importorskip("dask.distributed")
    out = tmp_path / "d.jsonl"
    proc = subprocess.Popen([sys.executable, "-W", "ignore", "-m", "adrc_mj.front.cli", "sweep", "--scenario",
                             "mount", "--omega-o", "100:1000:40:log", "--seeds", "40", "--set", "T=6", "--out",
                             str(out), "--backend", "dask", "--jobs", "2", "--no-progress"], stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while (not out.exists() or out.stat().st_size < 2000) and time.monotonic() < deadline:
            time.sleep(0.2)
        os.killpg(proc.pid, signal.SIGINT)  # as Ctrl-C at a terminal: the sweep and the cluster's processes
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130 and "Traceback" not in err and "interrupted; every finished run is in" in err
    assert 0 < len(read_rows(out, repair=True)) < 9600


def test_an_interrupted_dask_sweep_silences_every_logger_of_the_cluster_with_its_own_level():
    """The teardown's closed-connection tracebacks come through ``tornado.application``, which dask's config gives
    its own level and handler: silencing the parents alone let one through on a CI run."""
    pytest.importorskip("dask.distributed")
    import logging
    from adrc_mj.core.backends import _cluster_loggers
    silenced = set(_cluster_loggers())
    own = {lg for name, lg in logging.root.manager.loggerDict.items() if isinstance(lg, logging.Logger)
           and name.split(".")[0] in ("distributed", "tornado", "asyncio") and (lg.level or lg.handlers)}
    assert logging.getLogger("tornado.application") in own and own <= silenced


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.2, 0.5, 1.0, 2.0, 3.5, 5.0])  # loading, simulating, saving, ending
def test_ctrl_c_during_plot_exits_130_and_leaves_no_partial_png(tmp_path, delay):
    exe = os.path.join(os.path.dirname(sys.executable), "adrc-mj")  # the console script a user runs
    proc = subprocess.Popen([exe, "plot", "--scenario", "sim-clean", "--out", str(tmp_path)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode in (0, 130), err  # 0: only if it was done before the signal came
    assert os.listdir(tmp_path) == (["sim-clean.png"] if proc.returncode == 0 or out else [])
    assert "Traceback" not in err and (proc.returncode == 130 or out.strip().endswith("sim-clean.png"))


def test_report_into_a_read_only_folder_fails_before_any_work(tmp_path):
    from adrc_mj.front.report import build_report

    ro = tmp_path / "ro"
    ro.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(ro)], capture_output=True)
    if mounted.returncode:  # as a user, a folder's mode does it; root writes through any mode
        if os.geteuid() == 0:
            pytest.skip(f"cannot mount a read-only tmpfs: {mounted.stderr.decode().strip()}")
        ro.chmod(0o555)
    try:
        start = time.perf_counter()
        with pytest.raises(OSError, match=r"cannot write into .*ro/report': (Read-only file system|Permission denied)"):
            build_report(ro / "report", quick=True)
        assert time.perf_counter() - start < 2
    finally:
        if not mounted.returncode:
            subprocess.run(["umount", str(ro)], check=True)


# ---------------------------------------------------------------------------------------------- the CLI


def test_cli_refuses_unbounded_requests_with_the_value_and_the_limit(tmp_path, capsys):
    assert main(["simulate", "--seeds", "100000"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("adrc-mj: error: --seeds: 100,000 seeds are not allowed: at most 1,000")
    assert "ADRC_MJ_MAX_SEEDS" in err
    assert main(["simulate", "--seed", "-3"]) == 2
    assert "--seed -3 is not allowed" in capsys.readouterr().err
    out = tmp_path / "s.jsonl"
    assert main(["sweep", "--scenario", "sim-clean", "--omega-o", "80", "--seeds", "1000000000",
                 "--out", str(out)]) == 2
    assert "(6,000,000,000 runs) is not allowed" in capsys.readouterr().err and not out.exists()
    assert main(["sweep", "--scenario", "sim-clean", "--omega-o", "80", "--jobs", "100000", "--out", str(out)]) == 2
    assert "n_jobs=100000 is not allowed: an integer number of workers >= 1 and <= " in capsys.readouterr().err
    assert main(["sweep", "--scenario", "sim-clean", "--omega-o", "80", "--out", "/dev/full"]) == 1
    assert capsys.readouterr().err == ("adrc-mj: error: '/dev/full' is not a regular file (a device, pipe or "
                                       "socket): a sweep file must be one\n")
    assert main(["video", "--seconds", "1e9", "--out", str(tmp_path / "v.mp4"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "seconds=1e+09 at fps=30 (30,000,000,000 frames) is not allowed" in err and "ADRC_MJ_MAX_SECONDS" in err
    assert not (tmp_path / "v.mp4").exists()


@pytest.mark.parametrize("overrides", [{"T": 1e9}, {"dt": 1e-12}])
def test_a_linear_run_out_of_proportion_is_refused_before_it_starts(overrides):
    from adrc_mj import simulate
    from adrc_mj.study.expectation import expected_costs
    from adrc_mj.tuning import tune
    with pytest.raises(ValueError, match="output samples.*not allowed"):
        simulate("sim-clean", "eso3", overrides=overrides)
    with pytest.raises(ValueError, match="output samples.*not allowed"):  # table --expected, tune --minimize
        expected_costs("sim-noisy", "eso3", overrides=overrides)
    with pytest.raises(ValueError, match="output samples.*not allowed"):  # table --tune
        tune("eso3", "sim-clean", overrides=overrides)


def test_expected_costs_refuse_a_run_whose_covariances_exceed_the_memory_limit():
    from adrc_mj.study.expectation import expected_costs
    # 2e7 samples: quick by the time bound, but 5-11 GB of per-chunk covariances
    with pytest.raises(ValueError, match=r"T=20000, dt=0.001 .* needs about 4.66 GiB of memory"):
        expected_costs("sim-noisy", "eso3", overrides={"T": 2e4})


def test_table3_with_rows_that_could_not_be_computed_exits_nonzero(capsys):
    import warnings

    from adrc_mj.front.cli import main
    from adrc_mj.mount.identify import PHASES
    from adrc_mj.tables import FINER_STEPS
    with warnings.catch_warnings(record=True) as caught:  # MuJoCo's resets warn, one per simulation
        warnings.simplefilter("always")
        assert main(["table", "3", "--set", "mount.disturbance.amplitude=1e300"]) == 2
    # AM RESO per phase, at the step and at the finer ones
    assert len([w for w in caught if "MuJoCo warned" in str(w.message)]) == 5 + len(PHASES) * (1 + len(FINER_STEPS))
    out, err = capsys.readouterr()
    assert out.count("| failed |") == 6 and "Table 3: no result for eso3, eso5, reso" in err


def test_table3_beyond_the_time_limit_is_refused_before_it_runs(capsys):
    from adrc_mj.front.cli import main
    start = time.perf_counter()
    assert main(["table", "3", "--set", "T=1e9"]) == 2
    assert "it would take at least about" in capsys.readouterr().err and time.perf_counter() - start < 10
