"""The committed identifications side by side, read from their files (nothing is fitted or replayed): the two
hypotheses of the 75 rad/s mode, Table 3 under each, the share of each posterior in which each of the paper's
findings holds, what the data determine, the held-out prediction against the naive baseline, and the refits under
the paper's rounding.

    python scripts/identification_report.py [--models models]
"""
import argparse
import json
import math
from pathlib import Path

HYPOTHESES = ("identified-mode-75.json", "identified-mode-free.json")
#: how much lower the other hypothesis's loss must be to win: chi-square with one degree of freedom (the mode's
#: prior dropped) at 95 %, over 2
DECISION = 3.84 / 2


def load(folder: Path, name: str):
    path = folder / name
    return json.loads(path.read_text()) if path.is_file() else None


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", default=str(Path(__file__).resolve().parent.parent / "models"))
    folder = Path(parser.parse_args().models)
    fits = {name: load(folder, name) for name in HYPOTHESES}
    fits = {n: f for n, f in fits.items() if f is not None}
    if not fits:
        raise SystemExit(f"no identification files in {folder}")
    label = {n: f["hypothesis"] for n, f in fits.items()}

    print("The two hypotheses of the 75 rad/s (loss = half the sum of squared residuals in units of their scatter; "
          "sigma_hat: the cells' scatter the residuals imply)\n")
    print("| hypothesis | loss | data | priors | sigma_hat | free mode [rad/s] | AM RESO peak [rad/s] | effective "
          "parameters | search: global, local | posterior: proposals, kept, acceptance, distinct, max R-hat, "
          "min effective size |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for n, f in fits.items():
        post = f.get("posterior", {})
        peak = f["table3"]["am-reso"].get("spectrum_peak")
        search = f["optimiser"]["search"]
        glob = search.get("global")
        local = 'converged' if search['converged'] else 'NOT converged'
        stage = (f"the mode's profile at {len(glob['points'])} modes" if glob and "points" in glob else
                 f"CMA-ES, {glob['generations']} generations" if glob else "")
        ended = (f"{stage}, {'converged' if glob['converged'] else 'NOT converged'}; "
                 f"{search['starts_at_best']} of {search['starts']} local runs at the best, {local}" if glob else
                 f"a local refit from {f['optimiser']['command'].partition('--start ')[2].split()[0]}, {local}")
        diag = (f", {max(post['r_hat'].values()):.2f}, {min(post['ess'].values()):.0f}" if "r_hat" in post else "")
        print(f"| {label[n]} | {f['loss']:.2f} | {f['data_loss']:.2f} | {f['prior_loss']:.2f} | {f['sigma_hat']:.3f} "
              f"| {f['unknowns']['mode']:.1f} | {peak:.1f} | {f['laplace']['effective_parameters']:.1f} | {ended} | "
              f"{post.get('proposals', '-')}, {post.get('kept', '-')}, "
              f"{100 * post.get('acceptance', math.nan):.0f} %, {post.get('distinct', '-')}{diag} |"
              if peak is not None else f"| {label[n]} | {f['loss']:.2f} | ... | AM RESO did not finish |")
    grids = {n: f["optimiser"]["search"]["global"]["points"] for n, f in fits.items()
             if "points" in (f["optimiser"]["search"].get("global") or {})}
    if grids:
        print("\nThe search's global stage: the mode held at each value, the other unknowns fitted by least squares "
              "from the priors' centres (loss; fail: AM RESO saturates or diverges, loss above 100)\n")
        for n, points in grids.items():
            print(f"* {label[n]}: " + ", ".join(f"{p['mode']:.1f} rad/s " + ("fail" if p["loss"] > 100 else
                                                                           f"{p['loss']:.2f}") for p in points))
    seeds = load(folder, "identified-seeds.json")
    if seeds is not None:
        print("\nCMA-ES, the alternative global stage, under seeds (`scripts/search_seeds.py`: `identify --global "
              "cma`, no posterior)\n")
        print("| hypothesis | seed | loss | free mode [rad/s] | global stage | evaluations |")
        print("|---|---|---|---|---|---|")
        for r in seeds["searches"]:
            print(f"| {r['hypothesis']} | {r['seed']} | {r['loss']:.2f} | {r['unknowns']['mode']:.1f} | "
                  f"{r['global']['generations']} generations: {r['global']['stopped']} | {r['evaluations']} |")
    if len(fits) == 2:
        (na, a), (nb, b) = fits.items()
        nested = a["loss"] - 0.5 * a["residuals"]["prior mode"] ** 2
        print(f"\nThe hypotheses are nested: mode-75's optimum, its mode's prior dropped, is a point of mode-free at "
              f"loss {nested:.2f}; mode-free's fit is {'below' if b['loss'] <= nested else 'ABOVE'} it "
              f"({b['loss']:.2f}){'' if b['loss'] <= nested else ': that fit is not a global optimum'}.")
        # each hypothesis at the lowest loss any of its searches found: the search is not shown to be global
        searches = seeds["searches"] if seeds is not None else []
        low = {h: min([f["loss"]] + [r["loss"] for r in searches if r["hypothesis"] == h])
               for h, f in ((a["hypothesis"], a), (b["hypothesis"], b))}
        la, lb = low[a["hypothesis"]], low[b["hypothesis"]]
        better = lb < la - DECISION
        spread = {h: max(mine) - min(mine) for h in low
                  if (mine := [r["loss"] for r in searches if r["hypothesis"] == h])}
        print(f"\nAt the lowest loss each hypothesis's searches found ({la:.2f} and {lb:.2f}), mode-free's is "
              f"{la - lb:+.2f} below mode-75's; it must be {DECISION:.2f} below (chi-square, one degree of freedom, "
              f"95 %) to be better beyond the data's scatter: {'it is' if better else 'it is not'}, so the default "
              f"mount follows {'mode-free' if better else 'the card (mode-75)'}."
              + (" The seeds' searches spread by " + ", ".join(f"{h} {v:.2f}" for h, v in spread.items())
                 + "." if spread else ""))
    profile(load(folder, "identified-profile.json"))

    print("\nTable 3 under each (J_e in 1e-6 rad, J_u in N^2 m^2; the paper's beside)\n")
    print("| observer | paper J_e | " + " | ".join(f"{label[n]} J_e" for n in fits) + " | paper J_u | "
          + " | ".join(f"{label[n]} J_u" for n in fits) + " |")
    print("|---|---|" + "---|" * len(fits) + "---|" + "---|" * len(fits))
    first = next(iter(fits.values()))
    for o, row in first["table3"].items():
        je = [f"{f['table3'][o]['J_e'] * 1e6:.3f}" if "J_e" in f["table3"][o] else f["table3"][o]["status"]
              for f in fits.values()]
        ju = [f"{f['table3'][o]['J_u']:.3f}" if "J_u" in f["table3"][o] else "-" for f in fits.values()]
        print(f"| {o} | {row['paper_J_e'] * 1e6:.2f} | " + " | ".join(je) + f" | {row['paper_J_u']:.2f} | "
              + " | ".join(ju) + " |")

    print("\nThe paper's findings: the share of each posterior in which each holds, +- its standard error from the "
          "spread of each chain's own share (at the optimum: yes/no)\n")
    claims = list(first["findings"])
    print("| finding | " + " | ".join(label[n] for n in fits) + " |")
    print("|---|" + "---|" * len(fits))
    for c in claims:
        cells = []
        for f in fits.values():
            share = f.get("posterior", {}).get("findings", {}).get(c)
            se = f.get("posterior", {}).get("findings_se", {}).get(c)
            at = "yes" if f["findings"].get(c) else "no"
            spread = f" +- {100 * se:.0f}" if se is not None else ""
            cells.append(f"{100 * share:.0f}{spread} % ({at})" if share is not None else at)
        print(f"| {c} | " + " | ".join(cells) + " |")

    for n, f in fits.items():
        print(f"\nWhat the data determine under {label[n]}: the singular values of the data's Jacobian per prior width "
              "(below 1: the prior sets that direction), each with its largest parameters\n")
        for s, d in zip(f["laplace"]["singular_values"], f["laplace"]["directions"]):
            print(f"* {s:.3g}: " + ", ".join(f"{k} {v:+.2f}" for k, v in d.items()))

    held = load(folder, "identified-luenberger.json")
    if held is not None and "prediction" in held:
        p = held["prediction"]
        print(f"\nThe held-out prediction (fit to {', '.join(held['fit'])}, under {held['hypothesis']}): the AM rows' "
              f"score, the sum of log(model / paper)^2 over their cells, {p['model']:.3f}, against the naive "
              f"baseline's {p['naive_baseline']:.3f} (each AM row copied from its Luenberger counterpart's paper "
              f"values): {'a prediction' if p['predicts'] else 'no skill beyond the baseline'}.")

    refits = load(folder, "identified-roundings.json")
    if refits is not None:
        print(f"\nRefits under the paper's rounding (each Table 3 cell moved within +-0.005 of its printed value, "
              f"{len(refits['refits'])} draws; a local refit from the default's optimum)\n")
        names = list(refits["refits"][0]["unknowns"])
        print("| draw | loss | search | " + " | ".join(names) + " | " + " | ".join(claims) + " |")
        print("|---|---|---|" + "---|" * (len(names) + len(claims)))
        for r in refits["refits"]:
            s = r["search"]
            ended = (f"converged ({s['nfev']} steps)" if s["converged"] else
                     f"NOT converged: stopped after {s['nfev']} steps, {s['njev']} Jacobian(s)")
            print(f"| {r['rounding']} | {r['loss']:.2f} | {ended} | "
                  + " | ".join(f"{r['unknowns'][k]:.4g}" for k in names)
                  + " | " + " | ".join("yes" if r["findings"].get(c) else "no" for c in claims) + " |")


def profile(prof) -> None:
    """The free mode's profile loss (``scripts/profile_mode.py``): a row per mode, a column per continuation (the fit
    it starts from), the lowest of them the profile; and the decision read off it: each hypothesis's optimum is the
    profile's lowest point inside the box, mode-75's with its mode prior added."""
    if prof is None:
        return
    starts = sorted({(p["from"], p["from_mode"]) for p in prof["points"]}, key=lambda k: k[1])
    modes = sorted({p["mode"] for p in prof["points"]})
    print("\nThe free mode's profile (`scripts/profile_mode.py`): the mode held, the other seven unknowns refitted "
          "(least squares) from the neighbouring mode's optimum, a continuation from each fit; the loss with "
          "mode-free's priors, \"fail\" where AM RESO saturates or diverges (loss above 100), * where the refit "
          "stopped at its limit\n")
    print("| mode [rad/s] | " + " | ".join(f"from {n.removeprefix('identified-').removesuffix('.json')} at "
                                        f"{m:.1f}" for n, m in starts)
          + " | profile | + mode-75's prior | AM RESO peak [rad/s] | AM RESO destabilises at 380 or 600 |")
    print("|---|" + "---|" * len(starts) + "---|---|---|---|")
    best = {}
    for mode in modes:
        here = {(p["from"], p["from_mode"]): p for p in prof["points"] if p["mode"] == mode}
        cells = [("-" if k not in here else "fail" if here[k]["loss"] > 100 else
                  f"{here[k]['loss']:.2f}{'' if here[k]['converged'] else '*'}") for k in starts]
        low = best[mode] = min(here.values(), key=lambda p: p["loss"])
        peak = f"{low['peak']:.1f}" if low.get("peak") is not None else "-"
        destab = low["findings"].get("AM RESO works at 450 and destabilises at 380 or 600")
        fail = low["loss"] > 100
        print(f"| {mode:.4g}{'' if low['inside_box'] else ' (outside the box)'} | " + " | ".join(cells)
              + (" | fail | fail" if fail else f" | {low['loss']:.2f} | {low['loss_mode_75']:.2f}") + f" | {peak} | "
              + f"{'-' if destab is None else 'yes' if destab else 'no'} |")
    inside = [p for p in best.values() if p["inside_box"]]
    free, card = min(inside, key=lambda p: p["loss"]), min(inside, key=lambda p: p["loss_mode_75"])
    print(f"\nOn the profile, mode-free's lowest point is {free['loss']:.2f} at {free['mode']:.4g} rad/s and mode-75's "
          f"{card['loss_mode_75']:.2f} at {card['mode']:.4g} rad/s: {card['loss_mode_75'] - free['loss']:+.2f} apart, "
          f"where {DECISION:.2f} decides (each point is a local refit: an upper bound of its mode's best loss).")


if __name__ == "__main__":
    main()
