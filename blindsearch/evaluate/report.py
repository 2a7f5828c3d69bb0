"""From the runs' records to ``report.json``, ``report.md`` and the figures.

Everything in the report is a function of the configuration and the records alone (no
clock, no host), except the ``"run"`` block (wall time, workers, date): an evaluation that
was killed and resumed gives the same report as one that was not.

Measures (per run; the thesis's "distance to the goal" is the distance travelled):

* ``distance``: path length of the fingertip until it touched the goal, over the runs that
  reached it (``distance_mean``, ``distance_sd``, ``distance_median``); ``distance_all_mean``
  counts every run, a failed one with what it travelled in the time budget;
* ``time``: seconds to the goal, runs that reached it;
* ``u_mean``: the belief's U (nats) averaged over the first :data:`U_HORIZON` seconds, held
  at its last value after the run ended: lower is a faster reduction of uncertainty (the
  paper's Figure 7, right).

Comparisons are paired (same starts, same random streams): success by
:func:`blindsearch.stats.compare_success` (Newcombe interval, exact McNemar, verdict),
distance and ``u_mean`` by :func:`blindsearch.stats.compare_paired` (Wilcoxon signed-rank
on the pairs where both have a value). A finding is ``reproduced`` when its direction holds
and its paired test gives p < :data:`ALPHA`; ``None`` when the evaluation lacks what it
needs (a controller not run, fewer than :data:`MIN_PAIRS` pairs to test).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from blindsearch.evaluate.plan import PAPER_PLACES, EvaluationConfig
from blindsearch.evaluate.runner import U_STEP, finite_or_none
from blindsearch.outputs import atomic_path
from blindsearch.stats import compare_paired, compare_success, success_interval

ALPHA = 0.05
MIN_PAIRS = 6
"""Fewer pairs than this and the exact Wilcoxon test cannot reach p < 0.05 (its smallest
two-sided p with n pairs is 2 / 2**n): the finding is "not evaluated", not "not reproduced"."""
U_HORIZON = 20.0
"""Seconds over which ``u_mean`` averages U."""

THESIS_UNIFORM = {"greedy": (1.54, 0.46), "gmr": (0.99, 0.14), "coastal": (1.13, 0.57)}
"""Mean (sd) distance to the goal in metres from starts uniform over the table, 100 trials
each (de Chambrier 2016, chapter 3; ``reference/anchors.md``)."""


def _stats(values: Sequence[float]) -> dict[str, float | None]:
    a = np.asarray([v for v in values if v is not None], dtype=float)
    if a.size == 0:
        return {"mean": None, "sd": None, "median": None}
    sd = finite_or_none(a.std(ddof=1)) if a.size > 1 else None
    return {"mean": finite_or_none(a.mean()), "sd": sd, "median": finite_or_none(np.median(a))}


def u_mean(rec: dict[str, Any], horizon: float = U_HORIZON) -> float | None:
    """U averaged over the first ``horizon`` seconds (held at its last value after the end)."""
    u = [v for v in rec["u"] if v is not None]
    if not u:
        return None
    n = int(round(horizon / U_STEP)) + 1
    u = (u + [u[-1]] * n)[:n]
    return float(np.mean(u))


def summarise(recs: list[dict[str, Any]]) -> dict[str, Any]:
    """Success with its Wilson interval, distance and time of the runs that reached."""
    ok = [r for r in recs if r["reached"]]
    lo, hi = success_interval(len(ok), len(recs))
    d, t = _stats([r["distance"] for r in ok]), _stats([r["time"] for r in ok])
    failures: dict[str, int] = {}
    for r in recs:
        if not r["reached"]:
            failures[r["failure"]] = failures.get(r["failure"], 0) + 1
    return {"runs": len(recs), "reached": len(ok), "success": len(ok) / len(recs) if recs
            else None, "success_ci95": [lo, hi], "distance_mean": d["mean"],
            "distance_sd": d["sd"], "distance_median": d["median"],
            "distance_all_mean": _stats([r["distance"] for r in recs])["mean"],
            "time_mean": t["mean"], "time_median": t["median"],
            "u_mean": _stats([u_mean(r) for r in recs])["mean"],
            "reflex_starts_per_run": {k: float(np.mean([r["reflex_starts"].get(k, 0)
                                                        for r in recs]))
                                      for k in sorted({k for r in recs
                                                       for k in r["reflex_starts"]})},
            "failures": dict(sorted(failures.items()))}


def pair(a: list[dict[str, Any]], b: list[dict[str, Any]], name_a: str, name_b: str
         ) -> dict[str, Any]:
    """Paired comparison of two configurations' runs (same indices, same starts)."""
    assert [r["index"] for r in a] == [r["index"] for r in b]
    succ = compare_success([r["reached"] for r in a], [r["reached"] for r in b])

    def dist(rs: list[dict[str, Any]]) -> list[float]:
        return [r["distance"] if r["reached"] else math.nan for r in rs]

    def um(rs: list[dict[str, Any]]) -> list[float]:
        return [math.nan if u_mean(r) is None else u_mean(r) for r in rs]

    return {"a": name_a, "b": name_b, "success": succ,
            "distance": compare_paired(dist(a), dist(b)), "u_mean": compare_paired(um(a), um(b))}


def u_over_time(recs: list[dict[str, Any]], horizon: float) -> dict[str, list]:
    """Median and quartiles of U at each second over the runs still running."""
    n = int(round(horizon / U_STEP)) + 1
    t = [i * U_STEP for i in range(n)]
    med, q25, q75, count = [], [], [], []
    for i in range(n):
        v = np.array([r["u"][i] for r in recs if i < len(r["u"]) and r["u"][i] is not None])
        count.append(int(v.size))
        if v.size:
            a, m, b = np.percentile(v, [25, 50, 75])
            med.append(float(m)), q25.append(float(a)), q75.append(float(b))
        else:
            med.append(None), q25.append(None), q75.append(None)
    return {"t": t, "median": med, "q25": q25, "q75": q75, "n": count}


FINDING_WORDS = {True: "reproduced", False: "not reproduced", None: "not evaluated"}
"""How a finding's ``reproduced`` (True, False, None) reads."""


def _finding(claim: str, reproduced: bool | None, evidence: str) -> dict[str, Any]:
    return {"claim": claim, "reproduced": reproduced, "evidence": evidence}


def _p(p: float | None) -> str:
    return "n/a" if p is None or not math.isfinite(p) else (f"{p:.2g}" if p >= 1e-3
                                                            else f"{p:.1e}")


def findings(comp: dict[str, dict], pairs: dict[tuple[str, str], dict],
             teleport: dict[str, dict]) -> list[dict[str, Any]]:
    """The paper's and the thesis's claims, each reproduced or not, with the evidence."""
    out = []

    def lower(a: str, b: str, measure: str) -> tuple[bool | None, str]:
        if (a, b) not in pairs:
            return None, f"{a} or {b} was not run"
        c = pairs[(a, b)][measure]
        md, p = c["median_difference"], c["p_wilcoxon"]
        if c["pairs"] < MIN_PAIRS or not math.isfinite(md):
            return None, (f"{a} - {b}: {c['pairs']} pairs with a value in both, too few for "
                          f"the paired test to reach p < {ALPHA} (it needs {MIN_PAIRS})")
        ok = bool(md < 0 and math.isfinite(p) and p < ALPHA)
        why = "" if ok or md >= 0 else " (the direction holds, not significantly: more runs)"
        return ok, (f"{a} - {b}: median paired difference {md:+.3g} over {c['pairs']} pairs, "
                    f"Wilcoxon p = {_p(p)}{why}")

    ok1, ev1 = lower("gmr", "greedy", "u_mean")
    ok2, ev2 = lower("hybrid", "greedy", "u_mean")
    both = None if ok1 is None or ok2 is None else ok1 and ok2
    out.append(_finding("The learned policy and the hybrid reduce the uncertainty U faster "
                        f"than greedy (mean U over the first {U_HORIZON:.0f} s, paired)", both,
                        f"{ev1}; {ev2}"))
    dist = {k: v["distance_mean"] for k, v in comp.items() if v["distance_mean"] is not None}
    if "greedy" in dist and len(dist) > 1:
        longest = max(dist, key=dist.get)
        others = [k for k in dist if k != "greedy"]
        tests = [lower(k, "greedy", "distance") for k in others if (k, "greedy") in pairs]
        ok = None if any(t[0] is None for t in tests) else (
            longest == "greedy" and all(t[0] for t in tests))
        out.append(_finding("Greedy travels the longest from uniform starts", ok,
                            "mean distance (runs that reached): " + ", ".join(
                                f"{k} {v:.2f} m" for k, v in dist.items())
                            + "; " + "; ".join(t[1] for t in tests)))
    else:
        out.append(_finding("Greedy travels the longest from uniform starts", None,
                            "greedy, or any other controller, was not run or never reached"))
    if "hybrid" in dist and len(dist) > 1:
        shortest = min(dist, key=dist.get)
        tests = [lower("hybrid", k, "distance") for k in dist if k != "hybrid"
                 and ("hybrid", k) in pairs]
        ok = None if any(t[0] is None for t in tests) else (
            shortest == "hybrid" and all(t[0] for t in tests))
        out.append(_finding("The hybrid travels the shortest", ok,
                            f"shortest mean distance: {shortest}; "
                            + "; ".join(t[1] for t in tests)))
    else:
        out.append(_finding("The hybrid travels the shortest", None,
                            "hybrid, or any other controller, was not run or never reached"))
    if teleport:
        a = teleport["all"]
        ok = a["runs"] > 0 and a["recovered"] == a["runs"] and a["found"] == a["runs"]
        out.append(_finding("Every teleport recovered (the paper: 50 of 50)", ok,
                            f"belief recovered in {a['recovered']}/{a['runs']}, goal found in "
                            f"{a['found']}/{a['runs']} (Wilson 95 % "
                            f"{100 * a['found_ci95'][0]:.0f}-{100 * a['found_ci95'][1]:.0f} %)"))
    else:
        out.append(_finding("Every teleport recovered (the paper: 50 of 50)", None,
                            "no teleport runs (--teleport-runs 0 and --random-places 0, "
                            "or gmr not evaluated)"))
    for a, b in (("gmr", "greedy"), ("gmr", "coastal")):
        ta, tb = THESIS_UNIFORM[a][0], THESIS_UNIFORM[b][0]
        ok, ev = lower(a, b, "distance")
        out.append(_finding(f"From uniform starts {a} travels less than {b} (thesis: "
                            f"{ta:.2f} vs {tb:.2f} m)", ok, ev))
    return out


def teleport_summary(recs: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for place in [*PAPER_PLACES, "random", "all"]:
        rs = recs if place == "all" else [r for r in recs if r["place"] == place]
        if not rs:
            continue
        rec_n = sum(bool(r["recovered"]) for r in rs)
        found = sum(r["reached"] for r in rs)
        rel = _stats([r["relocalised_after"] for r in rs])
        out[place] = {"runs": len(rs), "recovered": rec_n,
                      "recovered_ci95": list(success_interval(rec_n, len(rs))),
                      "found": found, "found_ci95": list(success_interval(found, len(rs))),
                      "relocalised_median_s": rel["median"],
                      "time_median": _stats([r["time"] for r in rs if r["reached"]])["median"]}
    return out


def build_report(config: EvaluationConfig, records: list[dict[str, Any]],
                 model: dict[str, Any], versions: dict[str, Any]) -> dict[str, Any]:
    """``report.json``'s content (without its ``"run"`` block) from every run's record."""
    by: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in records:
        by.setdefault((r["experiment"], r["config"]), []).append(r)
    for v in by.values():
        v.sort(key=lambda r: r["index"])
    names = [c for (e, c) in by if e == "comparison"]
    comp_recs = {c: by[("comparison", c)] for c in names}
    comparison = {c: {"controller": rs[0]["controller"], "reflexes": rs[0]["reflexes"],
                      **summarise(rs)} for c, rs in comp_recs.items()}
    pairs: dict[tuple[str, str], dict] = {}
    for a in names:
        for b in names:
            if a != b:
                pairs[(a, b)] = pair(comp_recs[a], comp_recs[b], a, b)
    headline_pairs = [pairs[(a, b)] for (a, b) in pairs
                      if (a == "gmr" or (a == "hybrid" and b == "greedy")) and a != b]
    regions: dict[str, dict[str, Any]] = {}
    for c in names:
        for r in by.get(("regions", c), []):
            regions.setdefault(r["start_label"], {}).setdefault(c, []).append(r)
    regions = {reg: {c: summarise(rs) for c, rs in d.items()} for reg, d in regions.items()}
    abl = {}
    for (e, c), rs in by.items():
        if e == "ablations":
            base = comp_recs["gmr"][:len(rs)]
            abl[c] = {"reflexes": rs[0]["reflexes"], **summarise(rs),
                      "against_gmr": pair(rs, base, c, "gmr")["success"]}
    tel = teleport_summary(by.get(("teleport", "gmr"), []))
    tel_fail = [{k: r[k] for k in ("index", "place", "failure", "lost_place", "end_place",
                                   "end", "recovered")}
                for r in by.get(("teleport", "gmr"), []) if not r["reached"]]
    horizon = config.time_budget
    return {
        "config": config.to_dict(),
        "model": model,
        "starts": [r["start"] for r in comp_recs[names[0]]],
        "comparison": comparison,
        "pairs": headline_pairs,
        "thesis_uniform": {k: {"distance_mean": m, "distance_sd": s}
                           for k, (m, s) in THESIS_UNIFORM.items()},
        "regions": regions,
        "ablations": abl,
        "teleport": tel,
        "teleport_failures": tel_fail,
        "u_over_time": {c: u_over_time(rs, horizon) for c, rs in comp_recs.items()},
        "findings": findings(comparison, pairs, tel),
        "versions": versions,
    }


# ------------------------------------------------------------------------------ figures
def _pyplot() -> Any:
    """matplotlib's pyplot on the Agg backend (files only, no display)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    plt = _pyplot()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path


def plot_distances(report: dict[str, Any], records: list[dict[str, Any]], path: Path) -> Path:
    """Figure 7 (left): each controller's distances to the goal, sorted."""
    plt = _pyplot()

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for c in report["comparison"]:
        d = sorted(r["distance"] for r in records
                   if r["experiment"] == "comparison" and r["config"] == c and r["reached"])
        if d:
            ax.plot(np.arange(1, len(d) + 1), d, lw=1.6, label=c)
    ax.set(xlabel="run (sorted)", ylabel="distance to the goal (m)",
           title="from starts uniform over the table (runs that reached)")
    if ax.lines:
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no run reached the goal", ha="center", transform=ax.transAxes)
    fig.tight_layout()
    return _save(fig, path)


def plot_u(report: dict[str, Any], path: Path) -> Path:
    """Figure 7 (right): U over time, median and quartile band of the runs still running."""
    plt = _pyplot()

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for c, u in report["u_over_time"].items():
        t = np.array(u["t"])
        m = np.array([np.nan if v is None else v for v in u["median"]])
        lo = np.array([np.nan if v is None else v for v in u["q25"]])
        hi = np.array([np.nan if v is None else v for v in u["q75"]])
        (line,) = ax.plot(t, m, lw=1.5, label=c)
        ax.fill_between(t, lo, hi, color=line.get_color(), alpha=0.15, lw=0)
    ax.set(xlabel="time (s)", ylabel="U (nats)", title="belief uncertainty over time "
           "(median, quartiles)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def plot_trajectories(report: dict[str, Any], records: list[dict[str, Any]], scene: Any,
                      path: Path, demonstrations: dict[str, list[np.ndarray]] | None = None,
                      controller: str = "gmr") -> Path:
    """Figure 6: the learned policy's paths from each start region (top view; from the
    uniform starts when the evaluation ran no region starts), with the demonstrations from
    the same regions in the row above when given (``{region: [(T, 3) positions]}``)."""
    plt = _pyplot()
    from matplotlib.patches import Rectangle

    runs: dict[str, list[np.ndarray]] = {}
    for r in records:
        if r["experiment"] == "regions" and r["config"] == controller:
            runs.setdefault(r["start_label"], []).append(np.asarray(r["path"]))
    if runs:
        columns = [r.name for r in scene.start_regions if r.name in runs]
    else:
        columns = ["uniform"]
        runs["uniform"] = [np.asarray(r["path"]) for r in records
                           if r["experiment"] == "comparison" and r["config"] == controller]
    rows = []
    if demonstrations:
        demos = dict(demonstrations)
        if columns == ["uniform"]:
            demos = {"uniform": [p for v in demonstrations.values() for p in v]}
        rows.append(("demonstrations", demos))
    rows.append((controller, runs))
    # One start set: the panels side by side; several: a row per source, a column per set.
    side = len(columns) == 1
    shape = (1, len(rows)) if side else (len(rows), len(columns))
    fig, axes = plt.subplots(*shape, figsize=(3.4 * shape[1], 3.6 * shape[0]), squeeze=False)
    t, g, ws = scene.table, scene.goal, scene.workspace
    for i, (label, paths) in enumerate(rows):
        for j, reg in enumerate(columns):
            ax = axes[0, i] if side else axes[i, j]
            ax.add_patch(Rectangle(t.lo[:2], *t.size[:2], fc="0.9", ec="0.3"))
            ax.add_patch(Rectangle(g.lo[:2], *g.size[:2], fc="gold", ec="k"))
            for p in paths.get(reg, []):
                if len(p):
                    ax.plot(p[:, 0], p[:, 1], lw=0.7, alpha=0.8)
            ax.set(xlim=(ws.lo[0], ws.hi[0]), ylim=(ws.lo[1], ws.hi[1]), aspect="equal",
                   title=f"{label}: {reg} ({len(paths.get(reg, []))})")
            ax.tick_params(labelsize=7)
    fig.tight_layout()
    return _save(fig, path)


def demonstration_paths(dataset: str | Path, per_region: int = 10
                        ) -> dict[str, list[np.ndarray]]:
    """Up to ``per_region`` demonstrations' hand paths per start region, from a dataset."""
    from blindsearch.ingest.dataset import read_dataset

    ds = read_dataset(dataset)
    out: dict[str, list[np.ndarray]] = {}
    regions = ds.episodes["start_region"].astype(str).tolist() \
        if "start_region" in ds.episodes else [""] * len(ds)
    for i, reg in enumerate(regions):
        if len(out.setdefault(reg or "unknown", [])) >= per_region:
            continue
        f = ds.episode(i)
        f = f[f["valid"].astype(bool)]
        out[reg or "unknown"].append(f[["x", "y", "z"]].to_numpy()[::5])
    return out


def plot_teleport(report: dict[str, Any], path: Path) -> Path:
    """The false-belief experiment: goal found and belief recovered per place, with the
    Wilson intervals."""
    plt = _pyplot()

    places = [p for p in report["teleport"] if p != "all"]
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    x = np.arange(len(places))
    for k, (key, off) in enumerate((("recovered", -0.18), ("found", 0.18))):
        rate = [report["teleport"][p][key] / report["teleport"][p]["runs"] for p in places]
        ci = np.array([report["teleport"][p][f"{key}_ci95"] for p in places])
        ax.bar(x + off, rate, width=0.34, color=("tab:blue", "tab:green")[k],
               label="belief recovered" if key == "recovered" else "goal found")
        ax.errorbar(x + off, rate, yerr=[np.array(rate) - ci[:, 0], ci[:, 1] - rate],
                    fmt="none", ecolor="k", capsize=3, lw=1)
    ax.set_xticks(x, [p.replace("near the ", "") for p in places], fontsize=8)
    ax.set(ylim=(0, 1.05), ylabel="rate (Wilson 95 %)", title="after a teleport")
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    return _save(fig, path)


# ----------------------------------------------------------------------------- markdown
def _pct(ci: Sequence[float]) -> str:
    return f"{100 * ci[0]:.0f}-{100 * ci[1]:.0f} %"


def _m(v: float | None, fmt: str = ".2f") -> str:
    return "-" if v is None else format(v, fmt)


def _failures(f: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in f.items()) or "-"


def headline_table(report: dict[str, Any]) -> str:
    """The comparison as a markdown table (what the README and the demo show first)."""
    thesis = report["thesis_uniform"]
    lines = ["| controller | reflexes | reached | Wilson 95 % | distance (m), mean (sd) | "
             "thesis (m) | median time (s) | mean U, first 20 s (nats) |",
             "|---|---|---|---|---|---|---|---|"]
    for c, s in report["comparison"].items():
        th = thesis.get(c)
        ths = "-" if th is None else f"{th['distance_mean']:.2f} ({th['distance_sd']:.2f})"
        lines.append(
            f"| {c} | {', '.join(s['reflexes']) or 'none'} | {s['reached']}/{s['runs']} | "
            f"{_pct(s['success_ci95'])} | {_m(s['distance_mean'])} ({_m(s['distance_sd'])}) | "
            f"{ths} | {_m(s['time_median'], '.1f')} | {_m(s['u_mean'], '.2f')} |")
    return "\n".join(lines)


def summary_text(report: dict[str, Any]) -> str:
    """What ``evaluate`` and ``demo`` print: the comparison table, the paired success
    verdicts (each says "underpowered" where the runs are too few to tell two controllers
    apart, and the count of those is stated), then the findings."""
    n = report["config"]["runs"]
    lines = [f"Every controller from the same {n} starts uniform over the table "
             f"({report['config']['arm']}):", "", headline_table(report), "",
             "Paired (McNemar on success, Newcombe 95 % interval of the difference):"]
    for p in report["pairs"]:
        s = p["success"]
        lo, hi = s["difference_ci"]
        lines.append(f"  {p['a']} vs {p['b']}: {s['difference']:+.2f} ({lo:+.2f} to "
                     f"{hi:+.2f}), p = {s['p_mcnemar']:.2g}: {s['verdict']}")
    under = sum(p["success"]["verdict"] == "underpowered" for p in report["pairs"])
    if under:
        lines.append(f"  {under} of {len(report['pairs'])} comparisons are underpowered at "
                     f"{n} runs: more runs (--runs) to tell them apart.")
    lines += ["", "Findings:"]
    for f in report["findings"]:
        lines.append(f"  - {f['claim']}: {FINDING_WORDS[f['reproduced']]}")
    return "\n".join(lines)


def write_markdown(report: dict[str, Any], path: Path, figures: dict[str, str],
                   command: str) -> Path:
    """``report.md``: readable on its own, figures beside it."""
    cfg = report["config"]
    L = [f"# Evaluation of `{report['model'].get('path')}`", "",
         f"`{command}`", "",
         f"{cfg['runs']} paired starts uniform over the table a controller, arm "
         f"`{cfg['arm']}`, {cfg['n_particles']} particles, belief every {cfg['belief_every']} "
         f"control periods, time budget {cfg['time_budget']:g} s, seed {cfg['seed']}; "
         f"reflexes: `{cfg['reflexes']}` ("
         + ("every controller runs with every safety reflex" if cfg["reflexes"] == "all"
            else "the paper's setting: reflexes for the learned controllers only") + ").",
         "", "## Findings", ""]
    for f in report["findings"]:
        mark = FINDING_WORDS[f["reproduced"]]
        mark = f"**{mark}**" if f["reproduced"] is False else mark
        L.append(f"- {f['claim']}: {mark}. {f['evidence']}")
    L += ["", "## Comparison (experiment 2)", "", headline_table(report), "",
          "Distance and time: runs that reached the goal. Thesis: de Chambrier 2016, "
          "100 uniform starts each.", "", "### Paired comparisons", "",
          "| A vs B | success A - B (Newcombe 95 %) | McNemar p | verdict | distance "
          "A - B, median (Wilcoxon p) | mean U A - B (Wilcoxon p) |", "|---|---|---|---|---|---|"]
    for p in report["pairs"]:
        s, d, u = p["success"], p["distance"], p["u_mean"]
        L.append(f"| {p['a']} vs {p['b']} | {s['difference']:+.2f} ({s['difference_ci'][0]:+.2f}"
                 f" to {s['difference_ci'][1]:+.2f}) | {_p(s['p_mcnemar'])} | {s['verdict']} | "
                 f"{_m(finite_or_none(d['median_difference']), '+.2f')} m ({_p(d['p_wilcoxon'])}, "
                 f"{d['pairs']} pairs) | {_m(finite_or_none(u['median_difference']), '+.2f')} "
                 f"({_p(u['p_wilcoxon'])}) |")
    if report["regions"]:
        names = list(report["comparison"])
        L += ["", "## From each start region (experiment 1)", "",
              "| region | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
        for reg, d in report["regions"].items():
            L.append(f"| {reg} | " + " | ".join(
                f"{d[c]['reached']}/{d[c]['runs']}, {_m(d[c]['distance_mean'])} m"
                if c in d else "-" for c in names) + " |")
        L.append("")
        L.append("Cells: reached / runs, mean distance of the runs that reached.")
    if report["ablations"]:
        L += ["", "## Ablations: the learned policy without its safety reflexes", "",
              "| configuration | reflexes | reached | Wilson 95 % | vs full gmr (Newcombe 95 %)"
              " | verdict | failures |", "|---|---|---|---|---|---|---|"]
        for c, s in report["ablations"].items():
            a = s["against_gmr"]
            L.append(f"| {c} | {', '.join(s['reflexes']) or 'none'} | {s['reached']}/{s['runs']}"
                     f" | {_pct(s['success_ci95'])} | {a['difference']:+.2f} "
                     f"({a['difference_ci'][0]:+.2f} to {a['difference_ci'][1]:+.2f}) | "
                     f"{a['verdict']} | {_failures(s['failures'])} |")
    if report["teleport"]:
        L += ["", "## False beliefs (experiment 3)", "",
              f"gmr, started above the table with a perfect belief; at {cfg['teleport_at']:g} s"
              " the true tip is moved without telling the filter.", "",
              "| teleport to | runs | belief recovered (Wilson 95 %) | goal found (Wilson 95 %)"
              " | re-localised after (s, median) | time to goal (s, median) |",
              "|---|---|---|---|---|---|"]
        for place, s in report["teleport"].items():
            L.append(f"| {place} | {s['runs']} | {s['recovered']} ({_pct(s['recovered_ci95'])})"
                     f" | {s['found']} ({_pct(s['found_ci95'])}) | "
                     f"{_m(s['relocalised_median_s'], '.1f')} | {_m(s['time_median'], '.1f')} |")
        if report["teleport_failures"]:
            L += ["", "Failures: " + "; ".join(
                f"run {f['index']} ({f['place']}): {f['failure']}, ended {f['end_place']}"
                for f in report["teleport_failures"])]
    L += ["", "## Figures", ""]
    for title, name in figures.items():
        L.append(f"### {title}\n\n![{title}]({name})\n")
    v = report["versions"]
    m = report["model"]
    prov = m.get("provenance") or {}
    L += ["## Provenance", "",
          f"Model: `{m.get('path')}`, {m.get('n_components')} components, U feature "
          f"{m.get('u_feature')}, U bounds {m.get('u_bounds')}, fitted on "
          f"{prov.get('n_triples', '?')} triples (data sha256 "
          f"{str(prov.get('data_sha256', '?'))[:12]}); the whole provenance is in "
          "report.json.", "",
          "Software: " + ", ".join(f"{k} {val}" for k, val in v.items()), ""]
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(L) + "\n")
    return path
