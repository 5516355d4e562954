"""Does CMA-ES, the alternative global stage, find the basins? The search with CMA-ES (``identify --global cma``, then
least squares; no posterior) under each hypothesis and each seed, the losses and unknowns it ends at side by side,
to set beside the default search's (the mode's profile, which has no seed). Writes
``models/identified-seeds.json`` after each search (a crash loses at most the one in progress); with ``--logs``,
each search resumes from (or reuses) ``adrc-mj identify``'s log of the same hypothesis and seed,
``DIR/HYPOTHESIS-seedS.log.jsonl``.

    python scripts/search_seeds.py [--seeds 0,1] [--hypotheses mode-75,mode-free] [--logs DIR] [--out FILE]
"""
import argparse
import json
import time
from pathlib import Path

from adrc_mj.core.files import atomic_path
from adrc_mj.mount import identify as ident


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0,1")
    parser.add_argument("--hypotheses", default=",".join(ident.HYPOTHESES))
    parser.add_argument("--logs", default=None, help="a folder of identify's logs, HYPOTHESIS-seedS.log.jsonl")
    parser.add_argument("--out", default=str(Path(__file__).resolve().parent.parent / "models" /
                                              "identified-seeds.json"))
    args = parser.parse_args()
    searches = []
    for hypothesis in args.hypotheses.split(","):
        for seed in (int(s) for s in args.seeds.split(",")):
            start = time.perf_counter()
            log = Path(args.logs) / f"{hypothesis}-seed{seed}.log.jsonl" if args.logs else None
            problem = ident.Problem(hypothesis=hypothesis, log=log)
            result = ident.identify(problem, global_stage="cma", starts=2, seed=seed, progress=False)
            best = result["best"]
            values = problem.values(best["x"])
            glob = result["search"]["global"]
            searches.append({"hypothesis": hypothesis, "seed": seed, "loss": best["loss"],
                             "unknowns": {n: values[n] for n in problem.free},
                             "findings": ident.findings(best["costs"]),
                             "global": {k: glob[k] for k in ("generations", "evaluations", "stopped", "converged")},
                             "local": [{k: r[k] for k in ("loss", "converged", "nfev", "message")}
                                       for r in result["search"]["runs"]],
                             "evaluations": result["evaluations"], "wall_s": time.perf_counter() - start})
            print(f"{hypothesis} seed {seed}: loss {best['loss']:.3f}, mode {values['mode']:.1f} rad/s "
                  f"({time.perf_counter() - start:.0f} s)", flush=True)
            with atomic_path(args.out) as part:
                part.write_text(json.dumps({"searches": searches}, indent=1))


if __name__ == "__main__":
    main()
