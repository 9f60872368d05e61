"""Write the classical baselines of issue 39 into controllers/baselines.json.

Research script (not part of the package). For every baseline it reads the IBPM results
from the evaluation JSON files named below (written by run_all.sh and by the earlier runs
of docs/evaluation.md), computes the loop's stability with the fitted plate model (what
``gustctrl linear stability --model fitted --controller SPEC`` prints), and marks per task
the entry with the highest mean reward as ``best_for`` it. Existing entries keep their
label, spec and source; new fields: ``results``, ``stability``, ``best_for``,
``in_comparison`` (read by `gustctrl.deploy.registry.baseline_specs` / `best_classical`).

    .venv/bin/python lab/runs/classical_baselines/record.py
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from gustctrl.controllers import PID, LinearController, P, controller_from_spec
from gustctrl.linear import analysis

ROOT = Path(__file__).resolve().parents[3]
D = "lab/runs/classical_baselines"
FILE = ROOT / "controllers" / "baselines.json"
TASKS = {"quarter": ("single-15", "three-45", "eight-15"), "mid": ("three-45", "eight-15")}
EV = ("gustctrl evaluate -c @{spec} --plant ibpm --pivot {pivot} --cases {cases} --batch {b} "
      "--workers 1")


def _spec(path: str) -> dict:
    return json.loads((ROOT / path).read_text())


def _result(path: str, spec: dict) -> dict | None:
    """mean/std of ``spec``'s reward in the evaluation (or sweep) JSON ``path``."""
    f = ROOT / path
    if not f.exists():
        return None
    data = json.loads(f.read_text())
    if isinstance(data, dict) and "tuned" in data:          # sweep pid --out tune.json
        data = [data["eval"]["pid"], data["eval"]["best_p"]]
    if isinstance(data, dict):
        data = data.get("per_value") or data.get("results") or [data]
    items = data
    want = controller_from_spec(spec).spec()
    for r in items:
        if isinstance(r, dict) and r.get("controller") == want:
            return {"mean": round(r["mean"]["reward"], 2), "std": round(r["std"]["reward"], 2),
                    "n_cases": len(r["cases"]), "file": path}
    raise SystemExit(f"{path}: no result for {want}")


def _stability(spec: dict, pivot: str) -> dict:
    ctrl = controller_from_spec(spec)
    if isinstance(ctrl, P):
        ss = analysis.pid_statespace(ctrl.kp)
    elif isinstance(ctrl, PID):
        ss = analysis.pid_statespace(ctrl.kp, ctrl.ki, ctrl.kd, ctrl.tf)
    elif isinstance(ctrl, LinearController):
        ss = analysis.statespace_from_spec(ctrl.spec())
    z = analysis.loop_poles(ss, pivot, "fitted")
    rate = analysis.control_rate_pole(z)
    return {"model": "fitted", "spectral_radius": round(float(np.abs(z).max()), 6),
            "control_rate_pole": None if rate is None else round(abs(rate), 4)}


def main() -> None:
    data = json.loads(FILE.read_text())
    q, m = "quarter", "mid"
    pid_q, pid_m = data[q][1]["spec"], data[m][1]["spec"]
    track_m = {**pid_m, "kt": 1.0 / 0.03}
    # (pivot, label, spec, source, {cases: file}, in_comparison; None: where best_for any)
    rows = [
        (q, "best P (Kp=2)", data[q][0]["spec"], None, {
            "single-15": "docs/results/ibpm_pid_quarter_stable/tune.json",
            "three-45": "docs/results/ibpm_quarter_three/sweep_quarter.json",
            "eight-15": "controllers/ibpm_quarter_single/eval_eight15.json"}, True),
        (q, "tuned PID (IBPM)", pid_q, None, {
            "single-15": "docs/results/ibpm_pid_quarter_stable/tune.json",
            "three-45": "docs/results/ibpm_pid_quarter_stable/three45.json",
            "eight-15": "docs/results/ibpm_pid_quarter_stable/eight15.json"}, True),
        (m, "best P (Kp=50)", data[m][0]["spec"], None, {
            "three-45": "docs/results/ibpm_mid_three/sweep_mid.json",
            "eight-15": "docs/results/ibpm_mid_eight/baselines.json"}, True),
        (m, "tuned PID (IBPM)", pid_m, None, {
            "three-45": "docs/results/ibpm_mid_three/pid.json",
            "eight-15": "docs/results/ibpm_mid_eight/baselines.json"}, True),
        (m, "tuned PID, kt = 1/dt (IBPM)", track_m,
         EV.format(spec="pid_track.json", pivot=m, cases="three-45", b=45)
         + ", and the same with --cases eight-15 --batch 15: the mid-chord tuned PID with full "
         "back-calculation (kt = 1/dt), the expert of ibpm_mid_three_pid (docs/evaluation.md, "
         "Mid chord, three gusts)", {
             "three-45": "docs/results/ibpm_mid_three/pid_track.json",
             "eight-15": "controllers/ibpm_mid_three_pid/eval_eight15.json"}, None),
    ]
    for p, x0, kp in ((q, "5.425375041170585,285.46830835943086,0.04611685804459731", 2),
                      (m, "32.35064822786476,1924.8554025343649,1.9997567895534982", 50)):
        sets = {"single-15": f"{D}/{p}_single15_pid_three.json",
                "three-45": f"{D}/{p}_three45_pid_three.json", "eight-15": f"{D}/{p}_eight15.json"}
        rows.append((p, "PID tuned on three gusts (IBPM)", _spec(f"{D}/pid_three_{p}.json"),
                     f"gustctrl sweep pid --plant ibpm --pivot {p} --cases train:three-6 "
                     f"--eval-cases '' --budget 10 --x0 {x0} --compare-kp {kp} "
                     f"--stable-on fitted --workers 1 --batch 6 --out {D}/pid_three_{p}_tune "
                     "(from the single-gust PID), then "
                     + EV.format(spec="pid_three.json", pivot=p, cases="CASES", b="45")
                     + f"; results and files under results ({D}/run_all.sh)", sets, None))
        for kind, name in (("lqg", "LQG"), ("hinf", "H-infinity")):
            sets = {"single-15": f"{D}/{p}_single15_lqg_hinf.json",
                    "three-45": f"{D}/{p}_three45_lqg_hinf.json",
                    "eight-15": f"{D}/{p}_eight15.json"}
            rows.append((p, f"{name} (fitted model)", _spec(f"{D}/{kind}_{p}.json"),
                         f"gustctrl linear design {kind} --pivot {p} --model fitted --out "
                         f"{kind}.json (default weights), then "
                         + EV.format(spec=f"{kind}.json", pivot=p, cases="CASES", b="45")
                         + f"; results and files under results ({D}/run_all.sh)", sets, None))
    out = {"note": data["note"].split(" Each entry records")[0] + (
        " Each entry records its IBPM results per case set (results: mean and std of the "
        "episode reward, the evaluation JSON), its loop's stability with the fitted plate "
        "model (stability), and best_for: the tasks (case sets) on which it has the highest "
        "mean reward of the entries for its pivot, the best classical controller that a "
        "learned controller is measured against (issue 39; docs/evaluation.md, 'The best "
        "classical controller per task'). Entries with in_comparison false are kept for "
        "the record and left out of the built-in gustctrl compare."), q: [], m: []}
    old = {(p, e["label"]): e for p in (q, m) for e in data[p]}
    for p, label, spec, source, files, shown in rows:
        entry = dict(old.get((p, label), {}))
        entry.update(label=label, spec=spec)
        entry["source"] = source if source is not None else entry["source"]
        results = {c: r for c, f in files.items() if (r := _result(f, spec)) is not None}
        entry.update(results=results, stability=_stability(spec, p), best_for=[])
        entry["_shown"] = shown
        out[p].append(entry)
    for p in (q, m):
        for cases in TASKS[p]:
            scored = [e for e in out[p] if cases in e["results"]]
            max(scored, key=lambda e: e["results"][cases]["mean"])["best_for"].append(cases)
        for e in out[p]:
            shown = e.pop("_shown")
            e["in_comparison"] = bool(shown if shown is not None else e["best_for"])
    # one line per row of the linear controllers' matrices, not one per number
    text = re.sub(r"\[\s*([-+0-9.eE,\s]+?)\s*\]",
                  lambda mt: "[" + ", ".join(mt.group(1).split()).replace(",,", ",") + "]",
                  json.dumps(out, indent=2))
    FILE.write_text(text + "\n")
    for p in (q, m):
        for e in out[p]:
            res = {c: f"{r['mean']:.2f} +- {r['std']:.2f}" for c, r in e["results"].items()}
            print(p, e["label"], res, e["stability"], e["best_for"], e["in_comparison"])


if __name__ == "__main__":
    main()
