"""Sweeps: the grid, resuming, export, identical numbers on every backend (Dask for real), and bad input."""
import json
import math

import numpy as np
import pytest

from adrc_mj import simulate
from adrc_mj.front.sweep import CutRowWarning, export, grid, parse_omegas, read_rows, sweep

pytest.importorskip("dask.distributed")
SHORT = {"T": "6"}


def _grid():
    return grid("sim-noisy", ["eso3", "reso"], [30.0, 300.0], range(2), {**SHORT, "disturbance.amplitude": ["2", "3"]})


def _by_key(path):
    return {(r["observer"], r["omega_o"], r["seed"], r["overrides"]["disturbance.amplitude"]): r
            for r in read_rows(path)}


def test_parse_omegas_lists_and_ranges():
    assert parse_omegas("80,140,450") == [80.0, 140.0, 450.0]
    assert parse_omegas("10:30:3") == [10.0, 20.0, 30.0]
    assert parse_omegas("10:1000:3:log") == pytest.approx([10.0, 100.0, 1000.0])
    for bad, why in (("10:5", "START:STOP:N"), ("10:100:0", "N >= 1"), ("0:100:3", "START, STOP > 0"),
                     ("80,-1", "-1.0 is not allowed"), ("", "empty"), ("a,b", "numbers"), ("1:2:3:cubic", "log")):
        with pytest.raises(ValueError, match=why):
            parse_omegas(bad)


def test_grid_is_the_cartesian_product_and_checks_up_front():
    runs = _grid()
    assert len(runs) == 2 * 2 * 2 * 2
    assert len({r.key for r in runs}) == len(runs)
    with pytest.raises(ValueError, match="observers are empty"):
        grid("sim-noisy", [], [30.0], [0])
    with pytest.raises(ValueError, match="eso9x"):
        grid("sim-noisy", ["eso9x"], [30.0], [0])
    with pytest.raises(ValueError, match="no.such"):
        grid("sim-noisy", ["eso3"], [30.0], [0], {"no.such": "1"})
    with pytest.raises(ValueError, match="disturbance.amplitude='x'"):
        grid("sim-noisy", ["eso3"], [30.0], [0], {"disturbance.amplitude": ["1", "x"]})


def test_rows_match_simulate_and_a_rerun_skips_them(tmp_path):
    out = tmp_path / "s.jsonl"
    runs = _grid()
    assert sweep(runs, out, "local", n_jobs=2, progress=False) == {"done": 16, "skipped": 0}
    rows = _by_key(out)
    r = rows[("reso", 300.0, 1, 3)]
    want = simulate("sim-noisy", "reso", 300.0, {**SHORT, "disturbance.amplitude": "3"}, seed=1).costs
    assert {k: r[k] for k in want} == want
    assert r["status"] == "ok" and r["wall_s"] > 0
    assert sweep(runs, out, "local", progress=False) == {"done": 0, "skipped": 16}
    assert len(out.read_text().splitlines()) == 16


def test_an_interrupted_file_resumes_with_only_the_cut_run_redone(tmp_path):
    out = tmp_path / "new" / "s.jsonl"  # a folder that does not exist yet is made
    runs = _grid()[:6]
    sweep(runs, out, "local", n_jobs=1, progress=False)
    lines = out.read_text().splitlines(keepends=True)
    out.write_text("".join(lines[:3]) + lines[3][:25])  # killed while writing the fourth row
    with pytest.warns(CutRowWarning, match="line 4 is cut short"):
        assert len(read_rows(out)) == 3
    assert sweep(runs, out, "local", n_jobs=1, progress=False) == {"done": 3, "skipped": 3}
    assert len(read_rows(out)) == 6
    out.write_text(out.read_text().rstrip("\n"))  # killed between a row and its newline
    assert sweep(runs, out, "local", n_jobs=1, progress=False) == {"done": 0, "skipped": 6}
    assert out.read_text().endswith("}\n") and len(read_rows(out)) == 6
    (tmp_path / "bad.jsonl").write_text('{"scenario": 1}\n{"a": 2}\n')
    with pytest.raises(ValueError, match="line 1 is not a sweep row"):
        read_rows(tmp_path / "bad.jsonl")


def test_unstable_points_are_rows_not_errors(tmp_path):
    out = tmp_path / "s.jsonl"
    sweep(grid("sim-clean", ["am-reso", "reso"], [60.0, 10.0], [0], SHORT), out, "local", n_jobs=1,
          progress=False)
    status = {(r["observer"], r["omega_o"]): r["status"] for r in read_rows(out)}
    assert status[("am-reso", 60.0)] == "unstable"  # inside AM RESO's band 32-121 rad/s
    assert status[("reso", 10.0)] == "unstable"  # Luenberger RESO below 0.97 omega_r
    assert status[("reso", 60.0)] == "ok"


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_numbers(tmp_path):
    runs = _grid()
    sweep(runs, tmp_path / "local.jsonl", "local", n_jobs=2, progress=False)
    sweep(runs, tmp_path / "dask.jsonl", "dask", n_jobs=2, progress=False)
    a, b = _by_key(tmp_path / "local.jsonl"), _by_key(tmp_path / "dask.jsonl")
    assert a.keys() == b.keys() and len(a) == 16
    for k in a:
        assert {c: a[k][c] for c in ("J_e", "J_u", "J_f", "J_f_true")} == \
            {c: b[k][c] for c in ("J_e", "J_u", "J_f", "J_f_true")}


def test_unreachable_dask_address_and_unknown_backend_are_clear_errors(tmp_path):
    runs = _grid()[:1]
    with pytest.raises(ValueError, match="cannot reach the Dask scheduler at --address 'tcp://127.0.0.1:9'"):
        sweep(runs, tmp_path / "s.jsonl", "dask", address="tcp://127.0.0.1:9", progress=False)
    with pytest.raises(ValueError, match="unknown backend 'spark'"):
        sweep(runs, tmp_path / "s.jsonl", "spark", progress=False)
    with pytest.raises(ValueError, match="grid is empty"):
        sweep([], tmp_path / "s.jsonl", progress=False)
    with pytest.raises(ValueError, match="n_jobs=0"):
        sweep(runs, tmp_path / "s.jsonl", n_jobs=0, progress=False)


def test_a_listener_that_is_no_dask_scheduler_is_an_error_not_a_hang():
    import socket
    import threading

    from adrc_mj.core.backends import dask_client
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    accepted = []
    threading.Thread(target=lambda: accepted.append(server.accept()), daemon=True).start()  # accept, never reply
    address = f"tcp://127.0.0.1:{server.getsockname()[1]}"
    with pytest.raises(ValueError, match=f"no Dask scheduler answers at --address '{address}'"):
        dask_client(address, wait=2.0)
    server.close()


def test_export_csv_and_parquet(tmp_path):
    out = tmp_path / "s.jsonl"
    sweep(_grid()[:4], out, "local", n_jobs=1, progress=False)
    rows = read_rows(out)
    text = (tmp_path / "s.csv")
    export(rows, text)
    lines = text.read_text().splitlines()
    header = lines[0].split(",")
    assert len(lines) == 5 and "set:disturbance.amplitude" in header and "J_u" in header
    assert math.isclose(float(lines[1].split(",")[header.index("J_u")]), rows[0]["J_u"], rel_tol=1e-15)
    with pytest.raises(ValueError, match=".csv or .parquet"):
        export(rows, tmp_path / "s.xlsx")
    pq = pytest.importorskip("pyarrow.parquet")
    export(rows, tmp_path / "s.parquet")
    table = pq.read_table(tmp_path / "s.parquet").to_pydict()
    assert np.allclose(table["J_u"], [r["J_u"] for r in rows])


def test_sweep_cli_and_plot(tmp_path, capsys):
    from adrc_mj.front.cli import main
    out = tmp_path / "cli.jsonl"
    argv = ["sweep", "--scenario", "sim-noisy", "--observer", "eso3,am-reso", "--omega-o", "20:2000:5:log",
            "--set", "T=4", "--out", str(out), "--no-progress", "--jobs", "1"]
    assert main(argv) == 0
    assert "10 runs done, 0 already there" in capsys.readouterr().out
    assert main(argv) == 0
    assert "0 runs done, 10 already there" in capsys.readouterr().out
    assert main(["plot-sweep", str(out), "--out", str(tmp_path)]) == 0
    png = capsys.readouterr().out.strip()
    with open(png, "rb") as fh:
        assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
    assert main(["sweep", "--scenario", "sim-noisy", "--omega-o", "5:1", "--out", str(out)]) == 2
    assert "START:STOP:N" in capsys.readouterr().err
    assert main(["plot-sweep", str(tmp_path / "none.jsonl")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert json.loads(out.read_text().splitlines()[0])["overrides"] == {"T": 4}  # numbers stay numbers


def test_ray_gives_the_same_numbers(tmp_path):
    pytest.importorskip("ray")  # optional extra: run where it is installed
    runs = _grid()[:6]
    sweep(runs, tmp_path / "local.jsonl", "local", n_jobs=1, progress=False)
    sweep(runs, tmp_path / "ray.jsonl", "ray", n_jobs=2, progress=False)
    a, b = _by_key(tmp_path / "local.jsonl"), _by_key(tmp_path / "ray.jsonl")
    assert a.keys() == b.keys() and len(a) == 6
    assert all(a[k]["J_u"] == b[k]["J_u"] and a[k]["J_e"] == b[k]["J_e"] for k in a)
    with pytest.raises(ValueError, match="cannot reach the Ray cluster at --address '127.0.0.1:9'"):
        sweep(runs, tmp_path / "x.jsonl", "ray", address="127.0.0.1:9", progress=False)


def test_mount_runs_are_one_batch_with_the_numbers_of_single_runs(tmp_path):
    from adrc_mj.front.sweep import evaluate, grid, read_rows, sweep
    runs = grid("mount", ["eso3", "am-reso"], [140.0, 200.0], [0], {"T": "5.5"})  # am-reso at 200: unstable
    out = tmp_path / "mount.jsonl"
    assert sweep(runs, out, progress=False)["done"] == 4
    rows = {(r["observer"], r["omega_o"]): r for r in read_rows(out)}
    for r in runs:
        single = evaluate("mount", r.observer, r.omega_o, dict(r.overrides), seeds=(r.seed,))
        row = rows[(r.observer, r.omega_o)]
        assert row["status"] == single["status"] and row.get("J_e") == single.get("J_e")
    assert rows[("am-reso", 200.0)]["status"] == "unstable"


def test_a_grid_runs_each_point_once():
    runs = grid("sim-clean", ["eso3", "eso3"], [80.0, 90.0, 80], [0, 0, 1], {"T": ["10", "10.0", 10]})
    assert len(runs) == len({r.key for r in runs}) == 1 * 2 * 2 * 1
    assert parse_omegas("80,80") == [80.0, 80.0] and len(grid("sim-clean", ["eso3"], parse_omegas("80,80"), [0])) == 1


def test_a_registered_observer_runs_in_the_sweeps_worker_processes(tmp_path):
    from adrc_mj.core.observers import lti_observer, make_observer, register_observer, unregister_observer

    def build(omega_o, params):  # defined here, so it travels to the workers by value, as a script's would
        eso = make_observer("eso3", omega_o)
        return lti_observer("user-eso", omega_o, eso.C, eso.F, eso.G)
    register_observer("user-eso", build)
    try:
        runs = grid("sim-clean", ["user-eso", "eso3"], [80.0, 200.0], [0], SHORT)
        sweep(runs, tmp_path / "s.jsonl", "local", n_jobs=2, progress=False)
    finally:
        unregister_observer("user-eso")
    rows = {(r["observer"], r["omega_o"]): r for r in read_rows(tmp_path / "s.jsonl")}
    for w in (80.0, 200.0):  # the user's copy of the ESO is the ESO
        assert rows["user-eso", w]["status"] == "ok" and rows["user-eso", w]["J_e"] == rows["eso3", w]["J_e"]
