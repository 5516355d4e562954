"""adrc-mj: extended-state observers in an ADR controller, on the paper's linear plant and a MuJoCo telescope
mount. Each command's --help lists its options with their defaults; the docs are in the repository's docs/."""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import sys
import threading
import warnings

from adrc_mj.core.paper import TABLES, TARGET_JE
from adrc_mj.core.validation import check_seeds

# Each command imports what it runs where it runs it: scipy, MuJoCo and the sweep's backends take about a second
# to load, which neither ``adrc-mj --help`` nor a command that does not use them should wait for.
_OBSERVER_HELP = ("eso3, eso5, reso, am-eso3, am-eso5, am-reso; any order n as eso<n> / am-eso<n> (n <= 20), "
                  "resonant ones as reso / am-reso; beyond the paper: ceso<p> (p <= 8 stages), creso, kfeso<n> "
                  "(n <= 10), teso, neso and any registered observer (docs/observers.md)")


class _ScenarioNames:
    """The scenario names as argparse ``choices``, read from :mod:`scenarios` (which loads MuJoCo) only when an
    argument is checked or a command's help lists them (with a metavar, argparse does not list them earlier)."""

    def _names(self):
        from adrc_mj.scenarios import SCENARIOS
        return list(SCENARIOS)

    def __contains__(self, name):
        return name in self._names()

    def __iter__(self):
        return iter(self._names())


_SCENARIOS = _ScenarioNames()


def _overrides(pairs):
    out = {}
    for pair in pairs or ():
        key, sep, value = pair.partition("=")
        if not sep:
            raise ValueError(f"--set {pair!r}: expected KEY=VALUE")
        out[key.strip()] = value.strip()
    return out


def _seeds(n, first=0, sweep=False):
    """Seeds ``first`` .. ``first + n - 1``. One run holds every seed's signals at once, so their number is
    bounded (ADRC_MJ_MAX_SEEDS); a sweep runs each seed on its own, its grid bounded by its memory."""
    if n is not None and n < 1:
        raise ValueError(f"--seeds {n} is not allowed: it must be >= 1")
    if first < 0:
        raise ValueError(f"--seed {first} is not allowed: it must be >= 0")
    seeds = range(first, first + (n or 1))
    return seeds if sweep else check_seeds(seeds, "--seeds")


def _num(x):
    return f"{x:.2f}" if abs(x) >= 1 else f"{x:.4f}"


class _SearchProgress:
    """A progress line on stderr for each observer's omega_o search: evaluations so far and the last one's J_e
    (the searches take tens of evaluations, up to minutes on Monte Carlo seeds). None on a stderr that is no
    terminal (a log would fill with bars)."""

    def __init__(self):
        self.bar, self.observer = None, None

    def __call__(self, observer, omega_o, costs):
        from tqdm import tqdm
        if observer != self.observer:
            self.close()
            self.observer = observer
            self.bar = tqdm(desc=f"{observer}: searching omega_o", unit=" eval", leave=False, file=sys.stderr,
                            disable=None)
        self.bar.set_postfix_str(f"omega_o={omega_o:.4g} J_e={costs['J_e']:.4g}", refresh=False)
        self.bar.update()

    def close(self):
        if self.bar is not None:
            self.bar.close()
        self.bar = None


def cmd_keys(args):
    """Every dotted key of a scenario, with its value there."""
    from adrc_mj.core.overrides import key_values
    from adrc_mj.scenarios import get_scenario
    values = key_values(get_scenario(args.scenario))
    if args.json:
        print(json.dumps(values, indent=1))
        return
    width = max(map(len, values))
    for key, value in values.items():
        print(f"{key:<{width}}  {value!r}")


def cmd_simulate(args):
    from adrc_mj.simulation import simulate
    res = simulate(args.scenario, args.observer, args.omega_o, _overrides(args.set),
                   seeds=_seeds(args.seeds, args.seed), trace=False)
    row = res.summary()
    if res.cost_dt is not None:
        row["cost_dt"] = res.cost_dt
    print(json.dumps([row], indent=2) if args.json else
          "  ".join(f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()))


def cmd_table(args):
    from adrc_mj import tables

    req = tables.request(args.number, args.model, _overrides(args.set), args.seeds, args.tune, args.expected,
                         _observer_points(args.observer))
    if not args.json:  # rows are printed as they finish: an interrupted table keeps what it has done
        print("\n".join(tables.title(req)) + "\n")
        head = tables.header(req)
        print("| " + " | ".join(head) + " |\n" + "|---" * len(head) + "|", flush=True)
    done = []
    progress = _SearchProgress()
    try:
        for row in tables.rows(req, progress if not args.json else None):
            done.append(row)
            if not args.json:
                print(tables.line(req, row), flush=True)
    finally:
        progress.close()
    if args.json:
        print(json.dumps(done, indent=2))
    else:
        for text in tables.closing(req, done):
            print("\n" + text)
    failed = [r["observer"] for r in done if r["status"] in ("failed", "error")]
    if failed:  # every row is printed, but a table with rows that could not be computed is not a success
        raise RuntimeError(f"Table {args.number}: no result for {', '.join(failed)} (see the status column)")


def cmd_compare(args):
    """Every observer tuned to each setting's J_e, as the paper tunes; rows printed and saved as they finish, and
    taken from those files again by a rerun into the same folder (it resumes)."""
    from adrc_mj.compare import SETTINGS, compare, target
    from adrc_mj.core.files import atomic_path, check_writable
    from adrc_mj.core.observers import BEYOND, OBSERVERS
    from adrc_mj.front.plots import compare_figure

    settings = [s.strip() for s in args.setting.split(",") if s.strip()] if args.setting else list(SETTINGS)
    observers = _observers(args.observer) if args.observer else list(OBSERVERS + BEYOND)
    out = check_writable(args.out)
    overrides = _overrides(args.set)
    progress = _SearchProgress()
    done = {s: [] for s in settings}
    known = []  # the rows of an earlier, interrupted bench in the same folder: reused where they match
    for s in settings:
        path = out / f"compare-{s}.json"
        if path.is_file():
            try:
                rows = json.loads(path.read_text())
            except (json.JSONDecodeError, UnicodeDecodeError):
                rows = None
            if not isinstance(rows, list):
                raise ValueError(f"{path} is no compare file (not a JSON list of rows): move it, or give another "
                                 f"--out")
            known += rows
    rows = compare(settings, observers, overrides,
                   None if args.json else (lambda s, o, w, c: progress(f"{s} {o}", w, c)), known)
    try:
        for row in rows:
            progress.close()
            setting = row["setting"]
            if not args.json and not done[setting]:
                gap = "\n" if any(done.values()) else ""
                print(f"{gap}{setting}: every observer at J_e = {target(setting):g} (noise gain: RMS torque per RMS "
                      f"encoder noise, N m/rad)\n\n| observer | omega_o | J_e | J_u | J_f | noise gain | status |"
                      f"\n|---|---|---|---|---|---|---|", flush=True)
            done[setting].append(row)
            # a crash loses at most this row's search; an earlier run's other rows (observers, overrides) stay
            mine = {(r["observer"], json.dumps(r.get("overrides") or {}, sort_keys=True)) for r in done[setting]}
            others = [r for r in known if r.get("setting") == setting and
                      (r.get("observer"), json.dumps(r.get("overrides") or {}, sort_keys=True)) not in mine]
            with atomic_path(out / f"compare-{setting}.json") as part:
                part.write_text(json.dumps(done[setting] + others, indent=1))
            if not args.json:
                print("| " + " | ".join([row["observer"]] + [
                    f"{row[k]:.4g}" if isinstance(row.get(k), float) and row[k] == row[k] else "-"  # NaN: none
                    for k in ("omega_o", "J_e", "J_u", "J_f", "noise_gain")] + [row["status"]]) + " |", flush=True)
    finally:
        progress.close()
    figures = [compare_figure(done[s], str(out / f"compare-{s}.png"), overrides) for s in settings]
    if args.json:
        print(json.dumps([r for s in settings for r in done[s]], indent=2))
    else:
        print("\n" + "\n".join(figures))


def _override_grid(pairs):
    """``--set KEY=V`` or ``KEY=V1,V2,...`` (one more axis of the grid)."""
    return {k: v.split(",") if "," in v else v for k, v in _overrides(pairs).items()}


def cmd_sweep(args):
    """The grid observers x omega_o x seeds x overrides, appended to --out as each run finishes; resumable."""
    from adrc_mj.front.sweep import grid, parse_omegas, sweep
    omegas = [w for text in args.omega_o for w in parse_omegas(text)]
    runs = grid(args.scenario, _observers(args.observer), omegas, _seeds(args.seeds, sweep=True),
                _override_grid(args.set))
    try:
        counts = sweep(runs, args.out, args.backend, args.address, args.jobs, progress=not args.no_progress)
    except KeyboardInterrupt:
        print(f"\nadrc-mj: interrupted; every finished run is in {args.out}: the same command resumes",
              file=sys.stderr)
        raise
    print(f"{args.out}: {counts['done']} runs done, {counts['skipped']} already there, {len(runs)} in the grid")


def _sweep_rows(path):
    """The rows of a sweep file for a reader: a last line cut short is reported and skipped, the file untouched."""
    from adrc_mj.front.sweep import CutRowWarning, read_rows
    if not os.path.exists(path):
        raise ValueError(f"sweep file {path!r} does not exist")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", CutRowWarning)
        rows = read_rows(path)
    for w in caught:
        print(f"adrc-mj: warning: {w.message}", file=sys.stderr)
    return rows


def cmd_export(args):
    from adrc_mj.front.sweep import export
    rows = _sweep_rows(args.file)
    print(f"{export(rows, args.out)}: {len(rows)} rows")


def cmd_plot_sweep(args):
    from adrc_mj.front.plots import sweep_figure
    rows = _sweep_rows(args.file)
    if not rows:
        raise ValueError(f"sweep file {args.file!r} has no rows")
    scenarios = sorted({r["scenario"] for r in rows})
    name = os.path.splitext(os.path.basename(args.file))[0]
    print(sweep_figure(rows, os.path.join(args.out, f"{name}.png"),
                       title=f"{os.path.basename(args.file)} ({', '.join(scenarios)}): mean over seeds, band from "
                             "least to largest; x: unstable or diverged; o: torque saturated"))


def _observers(text):
    """``O[,O...]`` (default: the paper's six), each name checked."""
    from adrc_mj.core.observers import OBSERVERS, parse_name
    names = [o.strip() for o in text.split(",") if o.strip()] if text else list(OBSERVERS)
    if not names:
        raise ValueError(f"--observer {text!r} names no observer; known: {', '.join(OBSERVERS)}")
    for name in names:
        parse_name(name)
    return names


def cmd_tune(args):
    from adrc_mj.study.expectation import expected_costs
    from adrc_mj.mount.scenario import MountScenario
    from adrc_mj.scenarios import get_scenario
    from adrc_mj.simulation import simulate
    from adrc_mj.tuning import AtBracketEdge, minimize, tune
    overrides = _overrides(args.set)
    if args.minimize and args.target is not None:
        raise ValueError(f"--target {args.target:g} is for the search of the omega_o that reaches a J_e; --minimize "
                         f"{args.minimize} finds the least {args.minimize} instead: give one of the two")
    if args.max_J_u is not None and not args.minimize:
        raise ValueError(f"--max-J-u {args.max_J_u:g} bounds the control effort of --minimize's search: add "
                         f"--minimize J_e (or another cost)")
    target = TARGET_JE if args.target is None else args.target
    linear = not isinstance(get_scenario(args.scenario), MountScenario)
    seeds = _seeds(args.seeds)
    rows = []
    bar = _SearchProgress()
    for obs in _observers(args.observer):
        status = "ok"
        progress = None if args.json else (lambda w, c, o=obs: bar(o, w, c))
        try:
            if args.minimize:  # closed-form expectation on the linear scenarios, Monte Carlo seeds on the mount
                try:
                    omega, _ = minimize(obs, args.scenario, args.minimize, overrides, seeds, (args.low, args.high),
                                        expected=linear, max_J_u=args.max_J_u, progress=progress)
                except AtBracketEdge as edge:  # a result for this observer, not a failure of the others
                    omega, status = edge.omega_o, str(edge)
            else:
                omega = tune(obs, args.scenario, target, overrides, seeds, bracket=(args.low, args.high),
                             progress=progress)
        finally:
            bar.close()
        if args.minimize and linear:
            row = expected_costs(args.scenario, obs, omega, overrides)
        else:
            res = simulate(args.scenario, obs, omega, overrides, seeds=seeds, trace=False)
            row = {**res.summary(), "cost_dt": res.cost_dt}
        row["status"] = status
        rows.append(row)
        if not args.json:
            what = f"minimises E[{args.minimize}]" if args.minimize and linear else \
                f"minimises {args.minimize}" if args.minimize else f"gives {target:g}"
            if status != "ok":
                what = "is the bracket's edge, no interior minimum"
            print(f"{obs}: omega_o = {omega:.4f} {what} (" + ", ".join(
                f"{k} = {row[k]:.6g}" + (f" ± {row[k + '_std']:.3g}" if k + "_std" in row else "")
                for k in ("J_e", "J_u", "J_f")) + ")", flush=True)
    if args.json:
        print(json.dumps(rows, indent=2))


def _observer_points(text):
    """``O[=W][,O[=W]...]``: each observer at omega_o W (default: the paper's); None (the paper's six) when empty."""
    if not text:
        return None
    items = [i.strip() for i in text.split(",") if i.strip()]
    names = _observers(",".join(i.partition("=")[0].strip() for i in items))
    out = []
    for item, name in zip(items, names):
        w = item.partition("=")[2].strip()
        try:
            out.append((name, float(w)) if w else name)
        except ValueError:
            raise ValueError(f"--observer {item!r}: omega_o {w!r} is not a number (write NAME=OMEGA_O)") from None
    return out


def _numbers(text, what, count):
    """``A,B[,C]``: ``count`` numbers (a tuple of at least two, at most ``count``), or ValueError naming them."""
    parts = [p.strip() for p in text.split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ValueError(f"{what} {text!r}: expected numbers separated by commas") from None
    if not 2 <= len(values) <= count:
        raise ValueError(f"{what} {text!r}: expected {'two' if count == 2 else f'two or {count}'} numbers")
    return values


def cmd_track(args):
    """Both axes on the sky: the on-sky error of each observer pair through each case, a table per case."""
    from adrc_mj.mount.sky import CASES
    from adrc_mj.mount.tracking import HEADER, cells, observers_on_both_axes, track_rows

    overrides = _overrides(args.set)
    cases = [c.strip() for c in args.case.split(",") if c.strip()] if args.case else list(CASES)
    if args.target:
        ra, dec = _numbers(args.target, "--target", 2)
        overrides.update({"reference.ra": ra, "reference.dec": dec})
        cases = ["target"]
    if args.site:
        site = _numbers(args.site, "--site", 3)
        overrides.update(dict(zip(("reference.lat", "reference.lon", "reference.height"), site)))
    if args.start:
        overrides["reference.start"] = args.start
    overrides.update({"reference.source": args.source, "j_hat_az": args.j_hat})
    pairs = observers_on_both_axes(_observer_points(args.observer_az), _observer_points(args.observer_el))
    if args.figure:
        from adrc_mj.core.files import check_writable
        check_writable(os.path.dirname(os.path.abspath(args.figure)))  # before the runs, not after
    trace = (args.figure_case or cases[0]) if args.figure else None
    if trace is not None and trace not in cases:
        raise ValueError(f"--figure-case {trace!r} is not one of the cases run: {', '.join(cases)}")
    rows = track_rows(cases, pairs, args.minutes, overrides, trace_case=trace)
    if args.figure:
        from adrc_mj.front.plots import sky_figure
        sky_figure(rows, args.figure, f"{trace}: {CASES.get(trace, 'the target')}; {args.minutes:g} min")
    rows = [{k: v for k, v in r.items() if k != "trace"} for r in rows]
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    source = args.source
    if source == "auto":
        try:
            import astropy  # noqa: F401
            source = "astropy"
        except ImportError:
            source = "closed form"
    for i, case in enumerate(cases):
        what = CASES.get(case, f"the target RA {overrides.get('reference.ra')}, Dec {overrides.get('reference.dec')}")
        gap = "\n" if i else ""  # a blank line between the cases' tables, none before the first
        print(f"{gap}{case}: {what}; {args.minutes:g} min ({source}), J_hat az {args.j_hat}\n\n"
              f"| {' | '.join(HEADER)} |\n" + "|---" * len(HEADER) + "|")
        for r in (r for r in rows if r["case"] == case):
            print(f"| {' | '.join(cells(r))} |")


def cmd_bode(args):
    from adrc_mj.frequency import h2_table
    from adrc_mj.front.plots import bode_figure
    overrides = _overrides(args.set)
    observers = _observer_points(args.observer)
    path = os.path.join(args.out, f"bode-{args.scenario}.png")
    bode_figure(args.scenario, path, observers=observers, overrides=overrides)
    rows = h2_table(args.scenario, **({"observers": observers} if observers else {}), overrides=overrides)
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    print(f"{path}\n\nnoise-to-torque and noise-to-estimate norms for samples held {rows[0]['hold']:g} s: RMS "
          f"output per unit RMS noise (N m/rad, (rad/s^2)/rad)\n")
    print("| observer | omega_o | w -> tau | w -> f_hat |\n|---|---|---|---|")
    for r in rows:
        print(f"| {r['observer']} | {r['omega_o']:g} | {r['h2_tau']:.4g} | {r['h2_f_hat']:.4g} |")


def cmd_plot(args):
    from adrc_mj.front.plots import paper_figure
    print(paper_figure(args.scenario, args.out, seed=args.seed, overrides=_overrides(args.set)))


def cmd_video(args):
    from adrc_mj.front.video import render_video
    info = render_video(args.out, observer=args.observer, omega_o=args.omega_o, seconds=args.seconds,
                        fps=args.fps, size=args.size, camera=args.camera, exaggerate=args.exaggerate,
                        overrides=_overrides(args.set), seed=args.seed, progress=not args.no_progress,
                        quality=args.quality, scenario=args.scenario, observer_el=args.observer_el)
    print(f"{info['path']}: {info['frames']} frames, {info['size'][0]}x{info['size'][1]} at {info['fps']} fps, "
          f"render {info['ms_per_frame']:.1f} ms/frame, {info['wall_s']:.1f} s in all")


def cmd_view(args):
    from adrc_mj.front.viewer import view
    info = view(observer=args.observer, omega_o=args.omega_o, seconds=args.seconds, exaggerate=args.exaggerate,
                overrides=_overrides(args.set), seed=args.seed)
    end = "window closed" if info["closed"] else "end of the run"
    print(f"{end} at t = {info['t']:.3f} s ({info['wall_s']:.1f} s of wall time): J_e = {info['J_e_arcsec']:.4f} "
          f"arcsec, J_u = {info['J_u']:.4g} N^2 m^2 so far")


def cmd_report(args):
    from adrc_mj.front.report import build_report
    info = build_report(args.out, quick=args.quick, progress=not args.no_progress, compare=args.compare,
                        track=args.track)
    print(f"{info['path']}: {info['bytes'] / 1e6:.1f} MB in {info['wall_s']:.0f} s")


def cmd_identify(args):
    """Fit the mount's unknowns to Table 3 and the paper's findings; the fit file, and a JSON Lines log to resume."""
    from adrc_mj.core.backends import BACKENDS, check_jobs, parallel_backend
    from adrc_mj.core.files import atomic_path
    from adrc_mj.mount import identify as ident

    if args.backend not in BACKENDS:
        raise ValueError(f"--backend {args.backend!r} is not allowed: one of {', '.join(BACKENDS)}")
    check_jobs(args.jobs, args.address)
    fit = [o.strip() for o in args.fit.split(",") if o.strip()]
    free = [n.strip() for n in args.free.split(",") if n.strip()] if args.free is not None else None
    targets = ident.paper_targets(fit, args.rounding) if args.rounding is not None else None
    start = None
    if args.start is not None:  # a local refit from another fit's optimum
        from adrc_mj.mount.scenario import load_identified
        load_identified(args.start)  # a file that is no fit fails here, naming it
        with open(args.start) as fh:
            start = json.load(fh)["unknowns"]
    log = args.log or (os.path.splitext(args.out)[0] + ".log.jsonl")
    problem = ident.Problem(fit=fit, free=free, hypothesis=args.hypothesis, targets=targets, log=log,
                            backend=args.backend)
    x_start = None if start is None else [ident.PARAMETERS[n].to_fit(start[n]) for n in problem.free]
    ident.check_posterior(problem, args.posterior)
    print(f"identify: fitting {', '.join(problem.free)} to Table 3's {', '.join(fit)} under {args.hypothesis}; every "
          f"evaluation in {log} (rerun the same command to resume)", file=sys.stderr, flush=True)
    try:
        with contextlib.ExitStack() as stack:
            if args.backend != "local":  # locally the compiled engine threads over each batch by itself
                stack.enter_context(parallel_backend(args.backend, args.address, args.jobs))
            result = ident.identify(problem, global_stage=args.global_stage, grid=args.grid,
                                    generations=args.generations, population=args.population,
                                    starts=args.starts, seed=args.seed,
                                    polish_nfev=args.jacobians, start=x_start, progress=not args.no_progress)
            lap = ident.laplace(problem, result["best"]["x"])
            best = result["best"]["x"]
            post = ident.posterior(problem, best, lap["covariance"], proposals=args.posterior, seed=args.seed + 1,
                                   archive=ident.typical_states(problem, best, lap["covariance"]),
                                   progress=not args.no_progress) if args.posterior else None
            if post is not None:
                refit = ident.refit_from_posterior(problem, result, post, polish_nfev=args.jacobians,
                                                   progress=not args.no_progress)
                if refit is not result:
                    result, lap = refit, ident.laplace(problem, refit["best"]["x"])
            out = ident.report(problem, result, lap, post)
    except KeyboardInterrupt:
        print(f"\nadrc-mj: interrupted; the evaluations so far are in {log}: the same command resumes",
              file=sys.stderr)
        raise
    out["optimiser"]["command"] = " ".join(["adrc-mj", *sys.argv[1:]]) if sys.argv else ""
    with atomic_path(args.out) as part:
        part.write_text(json.dumps(out, indent=1))
    print(json.dumps({k: out[k] for k in ("unknowns", "loss", "data_loss", "sigma_hat", "findings")}, indent=1))


class _Help(argparse.HelpFormatter):
    """Every option's default in its help (where it has one: a flag's False and a None that the help explains
    are left out), and no line broken inside a hyphenated name (``am-`` / ``eso5``)."""

    def _split_lines(self, text, width):
        import textwrap
        return textwrap.wrap(" ".join(text.split()), width, break_on_hyphens=False)

    def _fill_text(self, text, width, indent):
        import textwrap
        return textwrap.fill(" ".join(text.split()), width, initial_indent=indent, subsequent_indent=indent,
                             break_on_hyphens=False)

    def _get_help_string(self, action):
        if any(action.default is v for v in (None, False, argparse.SUPPRESS)) or "%(default)" in (action.help or ""):
            return action.help
        return f"{action.help} (default: %(default)s)"


def _version():
    from importlib.metadata import version  # not mujoco's own __version__: importing MuJoCo takes 0.3 s
    return f"adrc-mj {version('adrc-mj')} (MuJoCo {version('mujoco')}, gymnasium {version('gymnasium')})"


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the command is, so that every ``with`` and ``finally`` on the way out cleans up as for
    Ctrl-C: a partial output is removed, worker processes are stopped."""


def _compiling() -> bool:
    """Whether this thread is inside a numba compile (which holds numba's compiler lock)."""
    lock = sys.modules.get("numba.core.compiler_lock")
    return lock is not None and lock.global_compiler_lock.is_locked()


def _resend_after_compile(signum, waiting: threading.Event) -> None:
    """Send ``signum`` to the process again once the compile in flight has released numba's compiler lock: a
    Ctrl-C raised inside it lands in an llvmlite ctypes callback, which swallows it and leaves LLVM to crash
    (seen on CI: a segfault, and "Fatal Python error: PyThreadState_Get")."""
    lock = sys.modules["numba.core.compiler_lock"].global_compiler_lock

    def wait():
        with lock:
            pass
        waiting.clear()
        os.kill(os.getpid(), signum)
    threading.Thread(target=wait, daemon=True, name="adrc_mj-interrupt").start()


def main(argv=None):
    """The command line; returns the exit status: 0, 1 (a file), 2 (a bad request), 130 (Ctrl-C), 143 (SIGTERM)."""
    signals, waiting = [], threading.Event()  # waiting: a resend after the compile in flight is armed

    def interrupt(signum, frame):
        if _compiling():  # an exception raised inside LLVM's callbacks crashes the process: after the compile
            if not waiting.is_set():
                waiting.set()
                _resend_after_compile(signum, waiting)
            return
        signals.append(signum)
        raise Terminated if signum == signal.SIGTERM else KeyboardInterrupt

    main_thread = threading.current_thread() is threading.main_thread()
    previous = {s: signal.signal(s, interrupt) for s in (signal.SIGINT, signal.SIGTERM)} if main_thread else {}
    try:
        code = _main(argv)
    except Terminated:
        code = 143
    except KeyboardInterrupt:  # also while the parser or a command's modules load
        code = 130
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    if signals and code == 0:  # the signal came, and some library's code swallowed its exception
        code = 143 if signals[0] == signal.SIGTERM else 130
    return code


def run():
    """The console script (and ``python -m``): :func:`main`, then the interpreter's shutdown with Ctrl-C and
    SIGTERM ignored, so that a signal arriving as the command ends cannot turn its status into a death by signal."""
    code = main()
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, signal.SIG_IGN)
    if code in (130, 143):
        # interrupted, maybe while a C extension was importing: the interpreter's shutdown would run exit handlers
        # that can call into Python without the GIL ("Fatal Python error: PyThreadState_Get", once on CI at 0.5 s
        # into a plot); every output was already cleaned up on the way out of main, so nothing is left to shut down
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)
    sys.exit(code)


def _main(argv):
    parser = argparse.ArgumentParser(prog="adrc-mj", description=__doc__, formatter_class=_Help)
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_parser = sub.add_parser
    sub.add_parser = lambda *a, **kw: _add_parser(*a, formatter_class=_Help, description=kw.get("help"), **kw)

    def common(p, seeds=True, seeds_default="1"):
        p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario parameter")
        p.add_argument("--json", action="store_true", help="print a JSON list of rows")
        if seeds:
            p.add_argument("--seeds", type=int, default=None,
                           help=f"Monte Carlo over this many noise seeds (default: {seeds_default})")

    p = sub.add_parser("simulate", help="run one observer in one scenario")
    p.add_argument("--scenario", default="sim-clean", choices=_SCENARIOS, metavar="SCENARIO", help="%(choices)s")
    p.add_argument("--observer", default="am-eso5", help=_OBSERVER_HELP)
    p.add_argument("--omega-o", type=float, default=None, help="observer bandwidth [rad/s] (default: the paper's)")
    p.add_argument("--seed", type=int, default=0, help="the first noise seed")
    common(p)
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("keys", help="every --set key of a scenario, with its value there")
    p.add_argument("scenario", nargs="?", default="mount", choices=_SCENARIOS, metavar="SCENARIO",
                   help="%(choices)s")
    p.add_argument("--json", action="store_true", help="print a JSON object of keys to values")
    p.set_defaults(func=cmd_keys)

    p = sub.add_parser("table", help="reproduce a table of the paper, ours beside the paper's")
    p.add_argument("number", type=int, choices=sorted(TABLES), help="the paper's table: %(choices)s")
    p.add_argument("--tune", action="store_true", help="tune each omega_o to the common J_e = 0.01")
    p.add_argument("--expected", action="store_true",
                   help="expected costs and one-run std in closed form (no Monte Carlo)")
    p.add_argument("--model", default=None,
                   help="Table 3's mount: identified, estimated, another committed fit by name (mode-free, "
                        "mode-75, luenberger: models/identified-NAME.json) or an adrc-mj identify file (default: "
                        "identified)")
    p.add_argument("--observer", default=None, metavar="O[=W][,O[=W]...]",
                   help="the rows: observers, each at omega_o W (default: the paper's six at the paper's omega_o; "
                        "one the paper has no row for needs its =W or --tune, and is shown beside none)")
    common(p, seeds_default="20 for Table 2, else 1")
    p.set_defaults(func=cmd_table)

    p = sub.add_parser("sweep", help="the grid observers x omega_o x seeds x overrides, in parallel, resumable")
    p.add_argument("--scenario", required=True, choices=_SCENARIOS, metavar="SCENARIO", help="%(choices)s")
    p.add_argument("--observer", default=None, help="O[,O...] (default: all six). " + _OBSERVER_HELP)
    p.add_argument("--omega-o", nargs="+", required=True, metavar="LIST|START:STOP:N[:log]",
                   help="omega_o values: 80,140,450 or 10:1000:25:log")
    p.add_argument("--seeds", type=int, default=1, help="noise seeds 0..N-1 per point")
    p.add_argument("--set", action="append", metavar="KEY=VALUE[,VALUE...]",
                   help="override a scenario parameter; several values add an axis to the grid")
    p.add_argument("--out", required=True, help="JSON-lines file; rows are appended, done runs are skipped")
    p.add_argument("--backend", default="local", choices=["local", "dask", "ray"], help="where runs go: %(choices)s")
    p.add_argument("--address", default=None, help="scheduler address for dask (tcp://host:8786) or ray "
                                                   "(default: start one here)")
    p.add_argument("--jobs", type=int, default=None, help="worker processes (default: all cores)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("export", help="a sweep file as CSV or Parquet")
    p.add_argument("file", help="a sweep's JSON-lines file")
    p.add_argument("--out", required=True, help="OUT.csv or OUT.parquet")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("plot-sweep", help="J_u and J_e against omega_o from a sweep file")
    p.add_argument("file", help="a sweep's JSON-lines file")
    p.add_argument("--out", default="figures", help="folder of the PNG, FILE's name with .png")
    p.set_defaults(func=cmd_plot_sweep)

    p = sub.add_parser("tune", help="find the omega_o at which J_e reaches a target, or that minimises a cost")
    p.add_argument("--observer", default=None, help="O[,O...] (default: all six). " + _OBSERVER_HELP)
    p.add_argument("--scenario", default="sim-clean", choices=_SCENARIOS, metavar="SCENARIO", help="%(choices)s")
    p.add_argument("--target", type=float, default=None,
                   help=f"the J_e to reach: rad s on the linear plant, rad on the mount (default: the paper's "
                        f"{TARGET_JE:g})")
    p.add_argument("--minimize", default=None, choices=["J_e", "J_u", "J_f", "J_f_true"],
                   help="find the omega_o that minimises this cost (its expectation on the linear scenarios)")
    p.add_argument("--max-J-u", dest="max_J_u", type=float, default=None,
                   help="with --minimize: bound the control effort, J_u <= this")
    p.add_argument("--low", type=float, default=1.0, help="the search's lowest omega_o [rad/s]")
    p.add_argument("--high", type=float, default=1e4, help="the search's highest omega_o [rad/s]")
    common(p)
    p.set_defaults(func=cmd_tune)

    p = sub.add_parser("compare", help="every observer tuned to the paper's J_e in each setting: J_u, J_f and the "
                                       "noise gain at equal tracking")
    p.add_argument("--setting", default=None, help="sim-clean, sim-noisy, mount, comma-separated (default: all three)")
    p.add_argument("--observer", default=None, help="O[,O...] (default: the paper's six and ceso2-5, creso, "
                                                    "kfeso3, kfeso5). " + _OBSERVER_HELP)
    p.add_argument("--out", default="figures", help="folder of compare-SETTING.json and compare-SETTING.png")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario parameter")
    p.add_argument("--json", action="store_true", help="print the rows as JSON")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("track", help="both axes on the sky: each observer pair through named cases (or a target), "
                                     "the on-sky error in arcsec")
    p.add_argument("--case", default=None, help="rising, transit-1deg, zenith-band, slew, comma-separated (default: "
                                                "all four; docs/sky.md)")
    p.add_argument("--target", default=None, metavar="RA,DEC", help="a J2000 target (deg) instead of the cases")
    p.add_argument("--site", default=None, metavar="LAT,LON[,HEIGHT]",
                   help="the site: latitude, east longitude (deg), height (m) (default: 52.4,16.9,80, Poznan)")
    p.add_argument("--start", default=None, metavar="ISO", help="UTC start (default: 2026-12-21T20:00:00Z)")
    p.add_argument("--minutes", type=float, default=10.0, help="sky time")
    p.add_argument("--observer-az", default=None, metavar="O[=W][,O[=W]...]",
                   help="the azimuth's observers (default: the paper's six at Table 3's omega_o)")
    p.add_argument("--observer-el", default=None, metavar="O[=W][,O[=W]...]",
                   help="the elevation's, one per azimuth observer or one for all (default: the azimuth's)")
    p.add_argument("--source", default="auto", choices=("auto", "astropy", "closed-form"),
                   help="the track: astropy where installed (auto), or the closed-form sidereal track")
    p.add_argument("--j-hat", default="fixed", choices=("fixed", "model"),
                   help="the azimuth's J_hat: fixed (30 kg m^2) or the model's J_az(el) each period")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a sky scenario parameter")
    p.add_argument("--figure", default=None, metavar="PNG", help="a figure of one case's on-sky errors and torques")
    p.add_argument("--figure-case", default=None, help="the case the figure shows (default: the first run)")
    p.add_argument("--json", action="store_true", help="print the rows as JSON")
    p.set_defaults(func=cmd_track)

    p = sub.add_parser("bode", help="the six observers' closed-loop frequency responses and noise H2 norms")
    p.add_argument("--scenario", default="sim-noisy", choices=_SCENARIOS, metavar="SCENARIO", help="%(choices)s")
    p.add_argument("--observer", default=None, metavar="O[=W][,O[=W]...]",
                   help="observers, each at omega_o W (default: the paper's six at the paper's omega_o; a name "
                        "the paper has no omega_o for needs its =W), e.g. eso3,ceso3=200")
    p.add_argument("--out", default="figures", help="folder of bode-SCENARIO.png")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario parameter")
    p.add_argument("--json", action="store_true", help="print the norms as JSON")
    p.set_defaults(func=cmd_bode)

    p = sub.add_parser("plot", help="Figure 1 or 2 (sim-clean, sim-noisy) or Figure 4 (mount), all six observers")
    p.add_argument("--scenario", default="sim-clean", choices=_SCENARIOS, metavar="SCENARIO", help="%(choices)s")
    p.add_argument("--out", default="figures", help="folder of SCENARIO.png")
    p.add_argument("--seed", type=int, default=0, help="noise seed")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario parameter")
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser("identify", help="fit the mount's unknown parameters to the paper's Table 3 and findings")
    p.add_argument("--fit", default=",".join(TABLES[3]["rows"]),
                   help="observers whose Table 3 rows are fitted (default all six; eso3,eso5,reso holds the AM "
                        "rows out)")
    p.add_argument("--free", default=None,
                   help="unknowns to fit, N[,N...] (default: all of adrc_mj.mount.identify.PARAMETERS)")
    p.add_argument("--hypothesis", default="mode-75", choices=["mode-75", "mode-free"],
                   help="the free mode's prior: near 75 rad/s (the card's and the paper's reading) or free")
    p.add_argument("--out", required=True, help="the identification file (JSON), e.g. models/identified.json")
    p.add_argument("--log", default=None, help="JSON Lines log of every evaluation (default: OUT with .log.jsonl)")
    p.add_argument("--backend", default="local",
                   help="where the replays run: local (the compiled engine on every core), dask or ray (batches of "
                        "64 replays per task)")
    p.add_argument("--address", default=None, help="a running Dask scheduler or Ray head (default: start one here)")
    p.add_argument("--jobs", type=int, default=None, help="workers of a cluster started here (default: one per core)")
    p.add_argument("--global", dest="global_stage", default=None, choices=["profile", "cma"],
                   help="the global stage: the mode's profile (the mode held at --grid values, the others fitted; "
                        "the default where the mode is fitted) or CMA-ES from the priors' centres")
    p.add_argument("--grid", type=int, default=5, help="the profile's modes, over the range the mode's prior allows")
    p.add_argument("--generations", type=int, default=20, help="CMA-ES's generations at most (--global cma)")
    p.add_argument("--population", type=int, default=16, help="CMA-ES's population: one batch of replays")
    p.add_argument("--starts", type=int, default=1,
                   help="local searches, from the global stage's best points (the profile maps the basins: one)")
    p.add_argument("--jacobians", type=int, default=32, help="Jacobians each local search may take at most")
    p.add_argument("--posterior", type=int, default=1024,
                   help="posterior proposals, 4 chains' worth per round (0: none)")
    p.add_argument("--rounding", type=int, default=None,
                   help="fit Table 3 with each cell moved within its printed rounding, by this seed's draw")
    p.add_argument("--start", default=None, help="an identification file: refit locally from its optimum")
    p.add_argument("--seed", type=int, default=0, help="the seed of CMA-ES (--global cma) and the posterior")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_identify)

    p = sub.add_parser("video", help="off-screen MP4 of the mount replay (H.264, 30 fps)")
    p.add_argument("--observer", default="reso", help=_OBSERVER_HELP)
    p.add_argument("--omega-o", type=float, default=None, help="observer bandwidth [rad/s] (default: Table 3's)")
    p.add_argument("--seconds", type=float, default=10.0, help="simulated (and video) seconds, > 0")
    p.add_argument("--out", default="mount.mp4", help="the MP4 file")
    p.add_argument("--fps", type=int, default=30, help="frames per second")
    p.add_argument("--size", default="640x480", choices=["640x480", "1280x720"], help="frame size: %(choices)s")
    p.add_argument("--camera", default="fixed", choices=["fixed", "track", "both"],
                   help="view: %(choices)s (both: side by side)")
    p.add_argument("--exaggerate", type=float, default=None,
                   help="azimuth motion scale, for the view only (default: 1000; 1 on the sky)")
    p.add_argument("--quality", default="medium", choices=["low", "medium", "high"],
                   help="render preset: %(choices)s (low: no shadows; high: MuJoCo's defaults)")
    p.add_argument("--seed", type=int, default=0, help="noise seed")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--scenario", default="mount", choices=["mount", "mount-estimated", "sky"],
                   help="%(choices)s (sky: both axes on a star track, --set reference.case=slew)")
    p.add_argument("--observer-el", default=None, help="the elevation's observer on the sky (default: --observer)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario parameter")
    p.set_defaults(func=cmd_video)

    p = sub.add_parser("view", help="the mount replay in an interactive window, in real time (needs a display)")
    p.add_argument("--observer", default="reso", help=_OBSERVER_HELP)
    p.add_argument("--omega-o", type=float, default=None, help="observer bandwidth [rad/s] (default: Table 3's)")
    p.add_argument("--seconds", type=float, default=None,
                   help="simulated seconds, > 0 (default: the scenario's T); closing the window ends sooner")
    p.add_argument("--exaggerate", type=float, default=1000.0, help="azimuth motion scale, for the view only")
    p.add_argument("--seed", type=int, default=0, help="noise seed")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario parameter")
    p.set_defaults(func=cmd_view)

    p = sub.add_parser("report", help="one self-contained HTML page: Tables 1-3 beside the paper's, the figures, "
                       "the video, the mount's parameters and the versions")
    p.add_argument("--out", required=True, help="folder for index.html (made if missing)")
    p.add_argument("--quick", action="store_true", help="a 2 s video instead of 10 s")
    p.add_argument("--compare", default=None, metavar="DIR",
                   help="a folder of adrc-mj compare files: their tables get a section of their own")
    p.add_argument("--track", default=None, metavar="JSON",
                   help="an adrc-mj track --json file: its tables get a section of their own")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_report)

    args = parser.parse_args(argv)
    try:
        args.func(args)
    except (ValueError, ArithmeticError, RuntimeError) as err:  # ArithmeticError: an overflow no check foresaw
        print(f"adrc-mj: error: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into head & co.: stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except OSError as err:  # a file that cannot be read or written (full disk, folder, locked sweep): named in err
        print(f"adrc-mj: error: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    run()
