"""Refit the default identification under the paper's rounding: each Table 3 cell moved by a uniform draw within
+-0.005 of its printed value (the printed digits are all the paper gives), a local refit from the committed
optimum for each draw; which of the paper's findings survive. Writes ``models/identified-roundings.json``.

    python scripts/refit_roundings.py [--draws 0,1,2] [--base models/identified.json] [--jacobians 16]
                                      [--out models/identified-roundings.json]
"""
import argparse
import json
import time
from pathlib import Path

from adrc_mj.core.files import atomic_path
from adrc_mj.mount import identify as ident
from adrc_mj.mount.params import model_path


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", default="0,1,2")
    parser.add_argument("--base", default=str(model_path("identified.json")), help="the fit to refit")
    parser.add_argument("--jacobians", type=int, default=16, help="at most this many Jacobians per refit")
    parser.add_argument("--out", default=str(Path(__file__).resolve().parent.parent / "models" /
                                              "identified-roundings.json"))
    args = parser.parse_args()
    base = json.loads(Path(args.base).read_text())
    refits = []
    for draw in (int(d) for d in args.draws.split(",")):
        start = time.perf_counter()
        problem = ident.Problem(fit=base["fit"], free=base["free"], hypothesis=base["hypothesis"],
                                targets=ident.paper_targets(base["fit"], rounding_seed=draw))
        x = [ident.PARAMETERS[n].to_fit(base["unknowns"][n]) for n in problem.free]
        result = ident.identify(problem, start=x, polish_nfev=args.jacobians, progress=False)
        best = result["best"]
        values = problem.values(best["x"])
        refits.append({"rounding": draw, "loss": best["loss"], "unknowns": {n: values[n] for n in problem.free},
                       "findings": ident.findings(best["costs"]), "search": result["search"]["runs"][0],
                       "wall_s": time.perf_counter() - start})
        print(f"draw {draw}: loss {best['loss']:.3f} ({time.perf_counter() - start:.0f} s)", flush=True)
        with atomic_path(args.out) as part:  # after each refit: a crash loses at most the one in progress
            part.write_text(json.dumps({"base": Path(args.base).name, "hypothesis": base["hypothesis"],
                                        "refits": refits}, indent=1))


if __name__ == "__main__":
    main()
