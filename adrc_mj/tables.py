"""The paper's Tables 1-3 reproduced: our costs beside the paper's, row by row.

:func:`request` checks what is asked, :func:`rows` computes the rows (each as it is done, so an interrupted table
keeps what it has), and :func:`title`, :func:`header`, :func:`cells` and :func:`closing` say how they read: a cost
cell is ``(ours, paper, difference)``, which ``adrc-mj table`` prints as ``ours / paper (difference)`` and the
HTML report lays out as three columns. Both show the same numbers because they format the same rows here.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from adrc_mj.core.observers import OBSERVERS, check_omega, parse_name
from adrc_mj.core.paper import TABLES, TARGET_JE, paper_row
from adrc_mj.core.validation import check_seeds

__all__ = ["TARGET_JE", "Request", "request", "rows", "title", "header", "cells", "line", "closing"]

#: Table 3's costs, as the replay gives them
MOUNT_COSTS = ("J_e", "J_u", "J_e_arcsec", "J_e_int", "J_u_int", "saturated")
#: AM RESO's cell is replayed at these multiples of the physics step's substeps too: its loop on the identified
#: mount is near marginal (linearised |z| within 1e-3 of 1), where its J_e can move with the step (1 % from a 4x
#: finer step at an earlier fit, ``scripts/convergence.py``), so its cell shows its range over the phases and steps
FINER_STEPS = (2, 4)


@dataclass(frozen=True)
class Request:
    """One table to compute: its number, the scenario (Table 3: the mount model's), overrides, noise seeds, and
    for Tables 1-2 whether each omega_o is tuned to J_e = 0.01 and whether the costs are expectations."""

    number: int
    scenario: object
    overrides: dict
    seeds: tuple
    tune: bool = False
    expected: bool = False
    observers: tuple = tuple((o, None) for o in OBSERVERS)  # (name, omega_o or None: the paper's, or tuned)

    @property
    def mount(self) -> bool:
        return self.number == 3


def request(number: int, model=None, overrides: dict | None = None, seeds: int | None = None, tune: bool = False,
            expected: bool = False, observers=None) -> Request:
    """A checked :class:`Request`. ``model`` (Table 3 only): ``identified`` (the committed fit, the default),
    ``estimated`` (the hand estimates), the NAME of another committed fit (``models/identified-NAME.json``: the
    other hypothesis, the Luenberger-only fit) or the path of an ``adrc-mj identify`` file. ``seeds``: how many
    noise seeds (default 20 for Table 2, else 1). ``observers``: names or ``(name, omega_o)`` (default: the
    paper's six); one the paper has no row for is shown beside none, at its given omega_o or tuned."""
    if number not in TABLES:
        raise ValueError(f"table {number!r} is not allowed: the paper's tables are {', '.join(map(str, TABLES))}")
    scenario = TABLES[number]["scenario"]
    mount = number == 3
    if model is not None:
        if not mount:
            raise ValueError("--model is for Table 3: the mount's model (identified, estimated or an identify file)")
        scenario = _mount_model(model)
    if mount and (tune or expected):
        raise ValueError(f"--{'tune' if tune else 'expected'} is for Tables 1-2: Table 3's observers were "
                         f"tuned by hand on the real mount, whose friction and saturation are not linear-Gaussian")
    if expected and seeds is not None:
        raise ValueError("--expected computes the mean over all noise realisations: it takes no --seeds")
    count = seeds if seeds is not None else (20 if number == 2 else 1)
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise ValueError(f"--seeds {count!r} is not allowed: it must be an integer >= 1")
    rows = []
    for item in OBSERVERS if observers is None else observers:
        name, w = item if isinstance(item, tuple) else (item, None)
        parse_name(name)
        if w is None and not tune and name not in TABLES[number]["rows"]:
            raise ValueError(f"the paper's Table {number} has no row for {name}: give its omega_o ({name}=W) or "
                             f"--tune it to the paper's J_e")
        rows.append((name, None if w is None else check_omega(w, f"{name}'s omega_o")))
    req = Request(number, scenario, dict(overrides or {}), check_seeds(range(count), "--seeds"), tune, expected,
                  tuple(rows))
    from adrc_mj.scenarios import get_scenario
    get_scenario(scenario, req.overrides)  # a bad key or value fails now, before any row
    return req


def _mount_model(name):
    from adrc_mj.mount.params import model_path
    from adrc_mj.mount.scenario import MOUNT_SCENARIOS, load_identified

    if name in ("identified", "estimated"):
        return MOUNT_SCENARIOS["mount" if name == "identified" else "mount-estimated"]
    try:
        return load_identified(model_path(f"identified-{name}.json"))
    except FileNotFoundError:
        return load_identified(name)


def rows(req: Request, progress=None):
    """Each observer's row, in the paper's order, as it is done: its costs (means over the seeds, ``_std`` with
    several), ``status`` and the paper's ``paper`` row. Table 3's six replays run as one compiled batch.
    ``progress(observer, omega_o, costs)``, if given, is called after each evaluation of an omega_o search
    (``tune``)."""
    if req.mount:
        yield from _mount_rows(req)
        return
    from adrc_mj.simulation import simulate
    from adrc_mj.study.expectation import expected_costs
    from adrc_mj.tuning import tune

    for obs, given in req.observers:
        paper = _paper(req.number, obs)
        omega = given if given is not None else paper and paper["omega_o"]
        if req.tune:
            omega = tune(obs, req.scenario, TARGET_JE, req.overrides, req.seeds, expected=req.expected,
                         progress=(lambda w, c, o=obs: progress(o, w, c)) if progress else None)
        if req.expected:
            row = expected_costs(req.scenario, obs, omega, req.overrides)
        else:
            res = simulate(req.scenario, obs, omega, req.overrides, seeds=req.seeds, trace=False)
            row = {**res.summary(), "cost_dt": res.cost_dt}
        yield {**row, "status": "ok", "paper": paper,
               **({"paper_omega_o": paper["omega_o"]} if req.tune and paper else {})}


def _mount_rows(req: Request):
    """AM RESO at 450 is replayed at each of the disturbance's phases the identification averages over
    (:data:`adrc_mj.mount.identify.PHASES`; unless the overrides set the phase): the experiment's phase is unknown,
    and where its loop is chaotic its J_e moves by up to 5 % with the phase; its cell is their mean ± std at the
    scenario's step, and beside it their range at that step and the :data:`FINER_STEPS` (its loop can be marginal)."""
    from adrc_mj.mount.identify import cell_overrides
    from adrc_mj.mount.replay import replay_many, replay_scenario

    def runs(obs, w, overrides):
        return [{"observer": obs, "omega_o": w if w is not None else paper_row(3, obs)["omega_o"], "seed": s,
                 "overrides": ov} for s in req.seeds for ov in cell_overrides(obs, overrides)]

    substeps = replay_scenario(req.scenario, req.overrides).mount.substeps
    plan = {obs: runs(obs, w, req.overrides) for obs, w in req.observers}
    finer = {obs: [r for k in FINER_STEPS for r in runs(obs, w, {**req.overrides, "mount.substeps": k * substeps})]
             for obs, w in req.observers if obs == "am-reso"}
    results = iter(replay_many([r for group in (plan, finer) for rs in group.values() for r in rs],
                               scenario=req.scenario))
    mine = {obs: [next(results) for _ in rs] for obs, rs in plan.items()}
    fine = {obs: [next(results) for _ in rs] for obs, rs in finer.items()}
    for obs, rs in plan.items():
        row = {"observer": obs, "omega_o": rs[0]["omega_o"], "paper": _paper(3, obs)}
        bad = [r for r in mine[obs] + fine.get(obs, []) if r.costs is None]
        if bad:
            yield {**row, "status": bad[0].status, "error": bad[0].error}
            continue
        for key in MOUNT_COSTS:
            values = [r.costs[key] for r in mine[obs]]
            row[key] = float(np.mean(values))
            if len(values) > 1:
                row[key + "_std"] = float(np.std(values))
            if obs in fine and key in ("J_e", "J_u"):
                every = values + [r.costs[key] for r in fine[obs]]
                row[key + "_range"] = [float(min(every)), float(max(every))]
        if obs in fine:
            row["range_substeps"] = [substeps, *(k * substeps for k in FINER_STEPS)]
        yield {**row, "status": "saturated" if row["saturated"] else "ok"}


def _paper(number: int, observer: str) -> dict | None:
    """The paper's row of ``observer`` in Table ``number``, or None where the paper has none."""
    return paper_row(number, observer) if observer in TABLES[number]["rows"] else None


def title(req: Request) -> list[str]:
    """The lines above the table: what it is, how a cell reads, and the overrides if any."""
    name = getattr(req.scenario, "name", req.scenario)
    if req.mount:
        lines = [f"Table 3: the experiment replayed on the MuJoCo mount ({name}), costs over t >= 5 s; J_e and J_u "
                 f"as means over the window (the comparison), integrals beside; each cell: ours / paper "
                 f"(difference); AM RESO: mean ± std [range] over the disturbance's phase, the range also over "
                 f"{' and '.join(f'{k}x' for k in FINER_STEPS)} finer physics steps (its loop can be marginal)"]
    elif req.expected:
        lines = [f"Table {req.number}: {name}, expected values in closed form; each cell: mean ± one-run std / paper "
                 f"(difference, paper's distance from the mean in one-run std)"]
    else:
        lines = [f"Table {req.number}: {name}, {len(req.seeds)} seed(s); each cell: ours / paper (difference)"]
    if req.overrides:
        lines.append("with " + ", ".join(f"{k}={v}" for k, v in req.overrides.items()) + ": the paper's values are "
                     "its own configuration's, not this one's")
    return lines


def header(req: Request) -> list[str]:
    """The column names; a cost column holds ``(ours, paper, difference)``."""
    if req.mount:
        return ["observer", "omega_o", "J_e [1e-6 rad] (arcsec)", "J_u [N^2 m^2]", "J_e integral [1e-6 rad s]",
                "J_u integral [N^2 m^2 s]", "status"]
    return ["observer", "omega_o", "J_e", "J_u", "J_f", "J_f_true"]


def _num(x):
    return f"{x:.2f}" if abs(x) >= 1 else f"{x:.4f}"


def _range(row: dict, key: str, scale: float) -> str:
    lo, hi = row.get(key + "_range", (None, None))
    return "" if lo is None else f" [{lo * scale:.3f}-{hi * scale:.3f}]"


def _difference(ours: float, paper: float | None, std: float | None = None) -> str:
    if paper is None:  # an observer beyond the paper's
        return ""
    diff = f"{100 * (ours / paper - 1):+.1f}%"
    if std:  # how many one-run standard deviations the paper's single run lies from the mean
        diff += f", {(paper - ours) / std:+.1f} sd"
    return diff


def cells(req: Request, row: dict) -> list:
    """One row's cells, in :func:`header`'s order: strings, and ``(ours, paper, difference)`` for each cost."""
    paper = row["paper"] or {}
    if req.mount:
        p_e, p_u = paper.get("J_e_1e-6", "-"), paper.get("J_u", "-")
        if "J_e" not in row:
            return [row["observer"], f"{row['omega_o']:g}", ("-", f"{p_e}", ""), ("-", f"{p_u}", ""), "-", "-",
                    row["status"]]
        e, std_e, std_u = row["J_e"] * 1e6, row.get("J_e_std"), row.get("J_u_std")
        ours_e = (f"{e:.3f}" + (f" ± {std_e * 1e6:.3f}" if std_e is not None else "") + _range(row, "J_e", 1e6)
                  + f" ({row['J_e_arcsec']:.3f}\")")
        ours_u = f"{row['J_u']:.3f}" + (f" ± {std_u:.3f}" if std_u is not None else "") + _range(row, "J_u", 1.0)
        status = row["status"] + (f" {100 * row['saturated']:.0f} % of the time" if row["saturated"] else "")
        return [row["observer"], f"{row['omega_o']:g}",
                (ours_e, f"{p_e}", _difference(e, paper.get("J_e_1e-6"), std_e and std_e * 1e6)),
                (ours_u, f"{p_u}", _difference(row["J_u"], paper.get("J_u"), std_u)), f"{row['J_e_int'] * 1e6:.2f}",
                f"{row['J_u_int']:.2f}", status]

    def cost(key):
        std = row.get(key + "_std")
        return (_num(row[key]) + (f" ± {_num(std)}" if std is not None else ""), f"{paper.get(key, '-')}",
                _difference(row[key], paper.get(key), std))
    tuned = row.get("paper_omega_o")
    omega = f"{row['omega_o']:.2f}" + (f" (paper {tuned:.2f})" if tuned else "")
    return [row["observer"], omega, cost("J_e"), cost("J_u"), cost("J_f"), _num(row["J_f_true"])]


def line(req: Request, row: dict) -> str:
    """One row as ``adrc-mj table`` prints it: a Markdown table line, a cost cell ``ours / paper (difference)``."""
    text = [c if isinstance(c, str) else f"{c[0]} / {c[1]}" + (f" ({c[2]})" if c[2] else "") for c in cells(req, row)]
    return "| " + " | ".join(text) + " |"


def closing(req: Request, done: list[dict]) -> list[str]:
    """The lines below the table: the cost grid's steps (Tables 1-2)."""
    if req.mount or not done:
        return []
    return ["costs integrated by Simpson's rule on a grid refined to each loop's fastest mode, step "
            + ", ".join(f"{r['observer']} {r['cost_dt'] * 1e3:.3g} ms" for r in done)]
