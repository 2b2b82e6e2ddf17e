"""Two-fidelity studies against one-fidelity studies on the analytic evaluator (issue #20 item 5).

`studies/ci_fidelity.toml` without infill (12 cheap + 6 expensive design points per mode, the
cheap level shifted and with a trend of its own) against the same study on the expensive level
alone with 8 design points per mode (a design of experiments of about the same stated cost: 160
against 144 core-seconds), and each with cost-aware infill (`optimise.infill`; two fidelities:
8 cheap + 3 expensive points per mode and 8 infill rounds; expensive only: 5 points per mode
and 3 rounds), for several study seeds. Per study: stated core-seconds and runs spent, and
per loading mode the regret of the confirmed recommendation (true optimum minus the true
loading rate there, in points) and whether it converged.

    python benchmarks/fidelity_study.py [--seeds 10] [--out benchmarks/results/fidelity_study.json]
"""
from __future__ import annotations

import argparse
import json
import tempfile
import warnings
from pathlib import Path

import pandas as pd

import studies
from studies.config import load_config, parse_config
from studies.evaluators import BumpEvaluator
from studies.runner import run_study

STUDY = Path(studies.__file__).parent / "ci_fidelity.toml"


def _variants(seed: int) -> dict[str, dict]:
    d = load_config(STUDY).to_dict()
    d["study"]["seed"] = seed
    d["optimise"]["pareto"]["enabled"] = False
    d["outputs"].update(plots=False, report=False)
    d["execution"]["jobs"] = 1
    single = json.loads(json.dumps(d))
    single.pop("fidelities")
    single["doe"]["n"] = 8
    single["optimise"].pop("budget_core_s")
    single["optimise"]["infill"] = 0
    plain = json.loads(json.dumps(d))
    plain["optimise"]["infill"] = 0
    # cost-aware infill: a smaller design of experiments (8 cheap + 3 expensive points per mode),
    # then rounds of one run per mode at the level of the largest EI per core-second
    infill = json.loads(json.dumps(d))
    infill["fidelities"][0]["doe_n"], infill["fidelities"][1]["doe_n"] = 8, 3
    infill["doe"]["n"] = 3
    infill["optimise"]["infill"] = 8
    single_infill = json.loads(json.dumps(single))
    single_infill["doe"]["n"] = 5
    single_infill["optimise"]["infill"] = 3
    return {"two fidelities": plain, "expensive only": single,
            "two fidelities + infill": infill, "expensive only + infill": single_infill}


def _one(name: str, data: dict, out: Path) -> dict:
    cfg = parse_config(data)
    result = run_study(cfg, out, progress=False, log_runs=False)
    runs = pd.read_csv(out / "runs.csv")
    recs = pd.read_csv(out / "recommendations.csv").set_index("group")
    cost = {"low": 1.0, "high": 10.0}
    row = {"study": name, "seed": cfg.study.seed, "runs": len(runs),
           "expensive_runs": int((runs["preset"] == "high").sum()),
           "core_s": float(runs["preset"].map(cost).sum())}
    for mode in ("ejection", "pushing"):
        r, opt = recs.loc[mode], BumpEvaluator.optimum(mode)
        true = BumpEvaluator.truth(r["barrel_ratio"], r["helical_angle"], mode)["loading_rate"]
        row[f"regret_{mode}"] = opt["loading_rate"] - true
        row[f"status_{mode}"] = result.status[mode]
    stage = runs["stage"]
    row["infill_runs"] = int((stage == "infill").sum())
    row["infill_expensive"] = int(((stage == "infill") & (runs["preset"] == "high")).sum())
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--out", default="benchmarks/results/fidelity_study.json")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(args.seeds):
            for name, data in _variants(seed).items():
                rows.append(_one(name, data, Path(tmp) / f"{name.replace(' ', '_')}-{seed}"))
                print(rows[-1], flush=True)
    df = pd.DataFrame(rows)
    df["worst"] = df[["regret_ejection", "regret_pushing"]].max(axis=1)
    df["within_1pct"] = (df[["regret_ejection", "regret_pushing"]].max(axis=1)
                         <= 0.01 * pd.Series([BumpEvaluator.optimum(m)["loading_rate"]
                                              for m in ("ejection", "pushing")]).min())
    summary = df.groupby("study").agg(runs=("runs", "mean"), expensive_runs=("expensive_runs", "mean"),
                                      core_s=("core_s", "mean"), regret_ejection=("regret_ejection", "mean"),
                                      regret_pushing=("regret_pushing", "mean"),
                                      worst_regret=("worst", "max"),
                                      within_1pct=("within_1pct", "mean"),
                                      infill_runs=("infill_runs", "mean"),
                                      infill_expensive=("infill_expensive", "mean"))
    print(summary.round(2).to_string())
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"rows": rows, "summary": summary.reset_index().to_dict("records")},
                                         indent=1, default=str) + "\n")


if __name__ == "__main__":
    main()
