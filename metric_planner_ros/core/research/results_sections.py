"""The sections of docs/RESULTS.md: the paper's numbers beside ours, formatting, model selection, the document.

Every function takes evaluations (``evaluate.evaluate_checkpoint`` output, or stored seed runs) and
returns Markdown lines; nothing here plans or trains.
"""
from __future__ import annotations

import math
import statistics
from pathlib import Path

REPORT_SUITES = ("paper", "stress", "random", "corridor")
MODES = ("guarded", "metric")

# ---------------------------------------------------------------------------- the paper's numbers
PAPER_BATCH = {  # Table "Per-scene breakdown": (pos cost, neg cost); all 12 succeed
    "goal_only": (2.3, 4.5), "1obs_centre": (2.3, 1.3e5), "1obs_shift": (2.4, 1.8e5), "1obs_corner": (2.2, 1.4e5),
    "1obs_far": (2.6, 9.7e4), "2obs_aligned": (2.7, 3.3e5), "2obs_diagonal": (2.7, 3.4e5),
    "2obs_vertical": (2.7, 3.7e5), "2obs_unseen": (2.7, 2.9e5), "3obs_cluster": (3.5, 4.9e5),
    "3obs_spread": (4.2, 4.7e5), "train": (2.6, 2.7e5),
}
PAPER_FRAME = {  # Table "Frame parameter ablation": scene -> (full pos, full neg, no-frame pos, no-frame neg)
    "1obs_centre": (2.3, 1.3e5, 12.7, 1.1e7), "2obs_aligned": (2.7, 3.3e5, 38.6, 1.1e8),
    "3obs_cluster": (3.5, 4.9e5, 46.2, 5.5e7), "goal_only": (2.3, 4.5, 2.3, 4.5), "train": (2.6, 2.7e5, 38.9, 3.4e7),
}
PAPER_FRAME_LABEL = {"1obs_centre": "1 obstacle", "2obs_aligned": "2 obstacles", "3obs_cluster": "3 obstacles",
                     "goal_only": "Goal only", "train": "Train scene"}
PAPER_STRESS = {  # Table "Compositional stress tests": (pos, neg); all 8 succeed
    "dense4_box": (25.7, 6.5e5), "dense4_row": (21.4, 7.5e5), "dense5_cross": (1684, 7.7e5),
    "dense5_mixed": (1452, 7.8e5), "dense6_plain": (3100, 9.4e5), "dense6_grid": (4385, 6.6e5),
    "overlap_050": (2.6, 4.2e5), "overlap_025": (2.5, 4.0e5),
}
PAPER_RANDOM = {"success": "100/100", "median_pos": 3.6, "geomean_sep": "> 1e4"}
PAPER_SPARSE = {"dense": "12/12", "topk6": "10/12"}


# ---------------------------------------------------------------------------- formatting helpers
def f3(v, nd=3):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if isinstance(v, str):
        return v
    return f"{v:.{nd}g}"


def fe(v):
    if v is None or isinstance(v, str):
        return "–" if v is None else v
    return f"{v:.2g}" if abs(v) < 100 else f"{v:.1e}".replace("e+0", "e").replace("e+", "e")


def fr(v, nd=4):
    return "–" if v is None else f"{v:.{nd}f}"


def fc(v):
    if v is None:
        return "–"
    if isinstance(v, str):
        return "∞" if v == "inf" else v
    return f"{v:+.3f}"


def status(r) -> str:
    if not r["feasible"]:
        return "infeasible"
    return "✓" if r["success"] else "✗"


def _med(xs):
    xs = [x for x in xs if x is not None]
    return statistics.median(xs) if xs else None


def _span(xs, fmt=fr):
    xs = [x for x in xs if x is not None]
    if not xs:
        return "–"
    lo, hi = min(xs), max(xs)
    return fmt(lo) if lo == hi else f"{fmt(lo)} – {fmt(hi)}"


def _rows(ev, suite, mode):
    return {r["name"]: r for r in ev["suites"][suite][mode]["scenes"]}


# ---------------------------------------------------------------------------- sections
def section_batch(ev) -> list[str]:
    g, m = _rows(ev, "paper", "guarded"), _rows(ev, "paper", "metric")
    lines = ["| scene | obs | paper pos | ours pos | Δ pos | paper neg | ours neg | neg ours/paper | ours separation "
             "| success g / m | length ratio g / m | clearance g / m |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, (pp, pn) in PAPER_BATCH.items():
        r, q = g[name], m[name]
        dpos = None if r["pos_cost"] is None else r["pos_cost"] - pp
        nr = None if r["neg_cost"] is None else r["neg_cost"] / pn
        lines.append(f"| {name} | {r['obstacles']} | {pp:g} | {f3(r['pos_cost'])} | {'–' if dpos is None else f'{dpos:+.2f}'} "
                     f"| {fe(pn)} | {fe(r['neg_cost'])} | {'–' if nr is None else f'{nr:.2g}×'} | {fe(r['separation'])} "
                     f"| {status(r)} / {status(q)} | {fr(r['length_ratio'])} / {fr(q['length_ratio'])} "
                     f"| {fc(r['clearance'])} / {fc(q['clearance'])} |")
    return lines


def _group_seed_table(runs, groups, suites, labels) -> list[str]:
    lines = ["| run | seeds | suite | guarded success | guarded median ratio | metric success | metric median ratio "
             "| metric min clearance | sep ≥ 1e3 (crossing) |", "|---|---|---|---|---|---|---|---|---|"]
    for g in groups:
        if g not in runs:
            continue
        seeds = sorted(runs[g])
        for suite in suites:
            if any(suite not in runs[g][s]["suites"] for s in seeds):
                continue
            sg = [runs[g][s]["suites"][suite]["guarded"]["summary"] for s in seeds]
            sm = [runs[g][s]["suites"][suite]["metric"]["summary"] for s in seeds]
            succ = lambda ss: " ".join(f"{x['success']}/{x['feasible']}" for x in ss)
            sep = " ".join(f"{x['crossing_sep_ge_1e3']}/{x['crossing_scenes']}" for x in sg)
            lines.append(f"| {labels.get(g, g)} | {','.join(map(str, seeds))} | {suite} | {succ(sg)} "
                         f"| {_span([x['median_length_ratio'] for x in sg])} | {succ(sm)} "
                         f"| {_span([x['median_length_ratio'] for x in sm])} "
                         f"| {_span([x['min_clearance'] for x in sm], fc)} | {sep} |")
    return lines


def section_frame(runs) -> list[str]:
    lines = ["Paper: pos / neg cost with and without frame parameters. Ours: median over seeds (guarded mode), "
             "metric-only success and median length ratio beside it.", "",
             "| scene | paper full pos / neg | paper no-frame pos / neg | recipe | ours full pos / neg (success g/m, ratio g) "
             "| ours no-frame pos / neg (success g/m, ratio g) |", "|---|---|---|---|---|---|"]
    for name, (fp, fn, ap, an) in PAPER_FRAME.items():
        for recipe in ("paper", "single"):
            cells = []
            for g in (recipe, f"{recipe}_noframe"):
                if g not in runs:
                    cells.append("not run")
                    continue
                rs = [_rows(runs[g][s], "paper", "guarded")[name] for s in sorted(runs[g])]
                rm = [_rows(runs[g][s], "paper", "metric")[name] for s in sorted(runs[g])]
                okg = sum(bool(r["success"]) for r in rs)
                okm = sum(bool(r["success"]) for r in rm)
                cells.append(f"{f3(_med([r['pos_cost'] for r in rs]))} / {fe(_med([r['neg_cost'] for r in rs]))} "
                             f"({okg}/{len(rs)} / {okm}/{len(rm)}, {fr(_med([r['length_ratio'] for r in rs]), 3)})")
            lines.append(f"| {PAPER_FRAME_LABEL[name]} (`{name}`) | {fp:g} / {fe(fn)} | {ap:g} / {fe(an)} | {recipe} "
                         f"| {cells[0]} | {cells[1]} |")
    return lines


def section_stress(ev) -> list[str]:
    g, m = _rows(ev, "stress", "guarded"), _rows(ev, "stress", "metric")
    lines = ["| scene | obs | paper pos | ours pos | paper neg | ours neg | ours separation | success g / m "
             "| length ratio g / m | clearance g / m |", "|---|---|---|---|---|---|---|---|---|---|"]
    for name, (pp, pn) in PAPER_STRESS.items():
        if name not in g:
            continue
        r, q = g[name], m[name]
        lines.append(f"| {name} | {r['obstacles']} | {pp:g} | {f3(r['pos_cost'])} | {fe(pn)} | {fe(r['neg_cost'])} "
                     f"| {fe(r['separation'])} | {status(r)} / {status(q)} | {fr(r['length_ratio'])} / "
                     f"{fr(q['length_ratio'])} | {fc(r['clearance'])} / {fc(q['clearance'])} |")
    return lines


def section_random(ev) -> list[str]:
    lines = ["| | paper | ours guarded | ours metric only |", "|---|---|---|---|"]
    s = {m: ev["suites"]["random"][m]["summary"] for m in MODES}
    lines.append(f"| success | {PAPER_RANDOM['success']} | {s['guarded']['success']}/{s['guarded']['feasible']} feasible "
                 f"({s['guarded']['infeasible']} infeasible) | {s['metric']['success']}/{s['metric']['feasible']} |")
    for key, lab in (("median_length_ratio", "median length ratio"), ("max_length_ratio", "max length ratio")):
        lines.append(f"| {lab} | not reported | {fr(s['guarded'][key])} | {fr(s['metric'][key])} |")
    lines.append(f"| min / median clearance | not reported | {fc(s['guarded']['min_clearance'])} / "
                 f"{fc(s['guarded']['median_clearance'])} | {fc(s['metric']['min_clearance'])} / "
                 f"{fc(s['metric']['median_clearance'])} |")
    lines.append(f"| median pos cost | {PAPER_RANDOM['median_pos']} | {f3(s['guarded']['median_pos_cost'])} "
                 f"| {f3(s['metric']['median_pos_cost'])} |")
    lines.append(f"| geometric-mean separation | {PAPER_RANDOM['geomean_sep']} | {fe(s['guarded']['geomean_separation'])} "
                 f"| {fe(s['metric']['geomean_separation'])} |")
    lines.append(f"| straight-crossing scenes with separation ≥ 1e3 | not reported | "
                 f"{s['guarded']['crossing_sep_ge_1e3']}/{s['guarded']['crossing_scenes']} | "
                 f"{s['metric']['crossing_sep_ge_1e3']}/{s['metric']['crossing_scenes']} |")
    if s["metric"]["failed"]:
        lines.append("")
        lines.append(f"Metric-only failures: {', '.join(s['metric']['failed'])}.")
    return lines


def section_sparse(runs) -> list[str]:
    lines = ["| recipe | gating | paper says | seeds | paper suite success g / m | median ratio g / m | random success g / m "
             "| random median ratio g / m |", "|---|---|---|---|---|---|---|---|"]
    for recipe in ("paper", "single"):
        for g, lab in ((recipe, "dense sigmoid (9 slots)"), (f"{recipe}_topk6", "sparse top-6")):
            if g not in runs:
                lines.append(f"| {recipe} | {lab} | {PAPER_SPARSE['dense' if g == recipe else 'topk6']} | not run | | | | |")
                continue
            seeds = sorted(runs[g])
            cell = lambda suite, m, key: " ".join(
                (f"{runs[g][s]['suites'][suite][m]['summary']['success']}/{runs[g][s]['suites'][suite][m]['summary']['feasible']}"
                 if key == "succ" else fr(runs[g][s]["suites"][suite][m]["summary"]["median_length_ratio"], 3))
                for s in seeds)
            lines.append(f"| {recipe} | {lab} | {PAPER_SPARSE['dense' if g == recipe else 'topk6']} | "
                         f"{','.join(map(str, seeds))} | {cell('paper', 'guarded', 'succ')} / {cell('paper', 'metric', 'succ')} "
                         f"| {cell('paper', 'guarded', 'r')} / {cell('paper', 'metric', 'r')} "
                         f"| {cell('random', 'guarded', 'succ')} / {cell('random', 'metric', 'succ')} "
                         f"| {cell('random', 'guarded', 'r')} / {cell('random', 'metric', 'r')} |")
    return lines


VAL_SUITES = ("validation", "anywhere_val", "rooms_val", "clicks", "gaps_val", "traps_val")


def selection_key(ev: dict) -> tuple:
    """The selection rule of docs/TRAINING.md on the validation splits only (smaller is better): most guarded
    successes, most metric-only successes, most deep crossings with separation >= 1e3, the smallest worst
    p90 length ratio over the suites, the smallest mean of their median length ratios."""
    su = [ev["suites"][s] for s in VAL_SUITES if s in ev["suites"]]
    g = [x["guarded"]["summary"] for x in su]
    m = [x["metric"]["summary"] for x in su]
    p90 = [x.get("p90_length_ratio") or math.inf for x in g]
    med = [x["median_length_ratio"] or math.inf for x in g]
    return (-sum(x["success"] for x in g), -sum(x["success"] for x in m),
            -sum(x.get("crossing_deep_sep_ge_1e3", 0) for x in g), max(p90, default=math.inf),
            sum(med) / max(len(med), 1))


def select_model(runs, group: str = "default") -> tuple[int, list[tuple[int, tuple]]]:
    """(chosen seed, [(seed, key)] ranked) among the seed runs of ``group`` (ties: smallest seed)."""
    ranked = sorted(((seed, selection_key(ev)) for seed, ev in runs.get(group, {}).items()),
                    key=lambda t: (t[1], t[0]))
    if not ranked:
        raise ValueError(f"no stored runs of group {group!r}")
    return ranked[0][0], ranked


def section_selection(runs, meta) -> list[str]:
    if "default" not in runs:
        return ["No stored `default` runs."]
    chosen, ranked = select_model(runs)
    lines = [f"Validation splits: {', '.join(VAL_SUITES)} (never used for reported results).", "",
             "| rank | seed | guarded successes | metric-only successes | deep crossings with sep ≥ 1e3 "
             "| worst p90 length ratio | mean median length ratio |", "|---|---|---|---|---|---|---|"]
    for i, (seed, key) in enumerate(ranked, 1):
        lines.append(f"| {i} | {seed}{' ← selected' if seed == chosen else ''} | {-key[0]} | {-key[1]} | {-key[2]} "
                     f"| {key[3]:.4f} | {key[4]:.4f} |")
    shipped = meta.get("seed") if meta.get("recipe") == "default" else None
    lines += ["", f"The rule selects `default` seed {chosen}; the shipped checkpoint is "
              f"`{meta.get('recipe')}` seed {meta.get('seed')}"
              + (" (consistent)." if shipped == chosen else " (**inconsistent: re-copy the selected run**).")]
    return lines


def section_corridor(ev, runs) -> list[str]:
    res = ev["suites"]["corridor"]
    gaps = list(res["guarded"].get("corridor", {}).keys())
    lines = ["Which rim-to-rim gaps the planner's path goes through (✓) rather than round (✗); "
             "for seed runs: number of seeds whose path goes through.", "",
             "| model | mode | " + " | ".join(gaps) + " |", "|---|---|" + "---|" * len(gaps)]
    for m in MODES:
        c = res[m].get("corridor", {})
        lines.append(f"| shipped | {m} | " + " | ".join("✓" if c.get(g) else "✗" for g in gaps) + " |")
    toll = {str(r.get("gap")): (r["pos_cost"] / r["length"] if r["pos_cost"] and r["length"] else None)
            for r in res["metric"]["scenes"]}
    lines.append("| shipped: metric cost / length of that path | metric | "
                 + " | ".join(f3(toll.get(g)) for g in gaps) + " |")
    for g in ("paper", "default"):
        if g not in runs:
            continue
        for m in MODES:
            cnt = []
            for gap in gaps:
                n = sum(1 for s in runs[g] if runs[g][s]["suites"].get("corridor", {}).get(m, {}).get("corridor", {}).get(gap))
                cnt.append(f"{n}/{len(runs[g])}")
            lines.append(f"| {g} | {m} | " + " | ".join(cnt) + " |")
    return lines


def section_separation(ev) -> list[str]:
    lines = ["Straight-crossing scenes of the paper and stress suites (guarded): how deep the straight segment "
             "goes into a disc and the separation it gets.", "",
             "| scene | straight-segment depth (max over discs) | neg cost (cheapest penetrating path) | separation |",
             "|---|---|---|---|"]
    import numpy as np
    from .evaluate import load_scenes
    from ..world.geometry import segments_clearance
    for suite in ("paper", "stress"):
        scenes = {s.name: s for s in load_scenes(suite)}
        for r in ev["suites"][suite]["guarded"]["scenes"]:
            if not r["straight_penetrates"]:
                continue
            s = scenes[r["name"]]
            depth = -float(np.min([segments_clearance(s.start[None], s.goal[None], d[None])[0] for d in s.obstacles]))
            cheapest = min(r["neg_paths"], key=lambda k: r["neg_paths"][k] or math.inf)
            lines.append(f"| {r['name']} | {depth:.3f} | {fe(r['neg_cost'])} ({cheapest}) | {fe(r['separation'])} |")
    scenes = {s.name: s for s in load_scenes("random")}
    buckets = [(0.0, 0.02), (0.02, 0.05), (0.05, 0.1), (0.1, 0.31)]
    counts = {b: [0, 0, []] for b in buckets}
    for r in ev["suites"]["random"]["guarded"]["scenes"]:
        if not (r["feasible"] and r["straight_penetrates"]):
            continue
        s = scenes[r["name"]]
        depth = -float(np.min([segments_clearance(s.start[None], s.goal[None], d[None])[0] for d in s.obstacles]))
        for b in buckets:
            if b[0] <= depth < b[1]:
                counts[b][1] += 1
                counts[b][0] += int(r["separation"] is not None and r["separation"] >= 1e3)
                counts[b][2].append(r["separation"])
    lines += ["", "Random suite, by how deep the straight segment enters a disc:", "",
              "| straight-segment depth | scenes | separation ≥ 1e3 | median separation |", "|---|---|---|---|"]
    for (lo, hi), (ok, n, seps) in counts.items():
        lines.append(f"| {lo:g} – {min(hi, 0.3):g} | {n} | {ok} | {fe(_med(seps))} |")
    return lines


# ---------------------------------------------------------------------------- document
def build_markdown(ev, runs, figures: list[str], wall_s: float, command: str, meta: dict, runs3=None) -> str:
    from . import results_generalization as gen
    runs3 = runs3 or {}
    v3 = sorted({e.get("planner_version", "unknown") for g in runs3.values() for e in g.values()})
    L: list[str] = []
    L += ["# Results", "",
          f"Generated by `{command}` in {wall_s:.0f} s on this machine (2 CPU cores; evaluates the shipped model on "
          "every suite in both modes, reads the stored seed runs, redraws the figures). Do not edit by hand.", "",
          f"Shipped model: `metric_planner_ros/weights/default.pt` — recipe `{meta.get('recipe')}`, seed "
          f"{meta.get('seed')}, {meta.get('epochs')} epochs, trained in {meta.get('wall_time_s')} s (campaign run, "
          "1 torch thread on the shared machine; see TRAINING.md for the wall time of the command); chosen on the "
          "validation splits by the rule in [TRAINING.md](TRAINING.md#selection-rule).", "",
          f"Source: commit `{meta.get('_commit', 'unknown')}`; planner/evaluation code version `{meta.get('_version')}`; "
          "the stored seed runs were evaluated with "
          f"{', '.join(f'`{v}`' for v in meta.get('_run_versions', [])) or '–'}"
          f"{' (the same code)' if meta.get('_run_versions') == [meta.get('_version')] else ' (NOT the same code: rerun the campaign)'}.",
          "",
          "## Definitions", "",
          "* **success**: the planner's start→goal path is collision-free against the exact discs (clearance > 0). "
          "Success is always shown with the length ratio beside it.",
          "* **pos cost**: metric cost ∫√(γ̇ᵀGγ̇) of the planner's path. **neg cost**: minimum metric cost over "
          "obstacle-penetrating paths — the straight start→goal segment when it penetrates, and start→centre→goal for "
          "every obstacle. **separation** = neg / pos (undefined without obstacles). A **deep crossing** is a scene "
          "whose straight segment enters a disc deeper than 2% of its radius.",
          "* **length ratio**: Euclidean length / exact shortest collision-free length (tangent visibility graph, "
          "`world.exact`); median, p90 and max over the suite's successful scenes. **clearance**: exact minimum "
          "distance to the disc rims (negative = penetrates).",
          "* **infeasible**: no collision-free path exists at all; reported as infeasible, never as success or failure.",
          "* modes: **guarded** (product default: grid edges that clip a disc are removed) and **metric** (guard off: "
          "the metric alone must keep the geodesic out of the discs — the paper's claim). In the tables `g / m` = "
          "guarded / metric only.",
          "* suites: `anywhere` (start and goal anywhere, 0–8 discs), `rooms` (non-square 5–25 m maps at other "
          "origins, 10–50 discs), `clicks` (start (−1, −1), goals on a 7×7 lattice, empty map and training scene), "
          "`gaps`, `traps` — their test splits (config/scenes/*_test.yaml; the validation splits are only for model "
          "selection) — and the paper's `paper`, `stress`, `random`.", ""]
    sections = [   # (title, lines under the title before the table, the table's lines)
        ("Start and goal anywhere, maps of any size (issue 10's targets)", [], gen.section_targets(ev)),
        ("Seed spread: the default recipe and the paper's", [], gen.section_seeds(runs)),
        ("Which lever closes which part of the gap (leave-one-out ablation)", [], gen.section_ablation(runs)),
        ('Per-scene breakdown (paper Table "Per-scene breakdown")', [], section_batch(ev) + [
            "", "The paper's positive costs (2.2–2.7 for paths whose Euclidean length is at least 2.83) are *below* "
            "the Euclidean length, i.e. its metric shrinks free space; our recipes keep G ≈ I away from obstacles, "
            "so our pos cost ≈ path length. Our neg costs are bounded by the model's h_max (√λ ≤ e^(h_max/2) per "
            "unit length)."]),
        ('Compositional stress tests (paper Table "Compositional stress tests")', [], section_stress(ev)),
        ("Random suite (100 scenes, 1–6 discs)", [], section_random(ev)),
        ('Frame-parameter ablation (paper Table "Frame parameter ablation")',
         [f"From the issue-3 campaign (single-scene recipes; `docs/results/runs_issue3/`, evaluated with planner "
          f"version {', '.join(v3) or '–'}, not re-run).", ""], section_frame(runs3)),
        ("Sparse-gating ablation", ["From the issue-3 campaign as above. Per seed, space-separated.", ""],
         section_sparse(runs3)),
        ("Model selection (validation splits only)", [], section_selection(runs, meta)),
        ("Corridor test", [], section_corridor(ev, runs)),
        ("Separation where the straight segment crosses a disc", [], section_separation(ev)),
        ("Figures", [], [line for f in figures for line in (f"![{Path(f).stem}](figures/{Path(f).name})", "")]),
    ]
    for title, intro, lines in sections:
        L += [f"## {title}", ""] + intro + lines + [""]
    L += ["## Closing note", ""]
    L += closing_note(ev)
    return "\n".join(L) + "\n"


def closing_note(ev) -> list[str]:
    from . import results_generalization as gen
    notes = []
    missed = [label for label, ok in gen.suite_checks(ev) if not ok]
    if missed:
        notes.append("* Targets the shipped model misses: " + "; ".join(missed) + ".")
    short = []
    for s in ("paper", "stress", "random", *gen.TEST_SUITES):
        for m in MODES:
            x = ev["suites"][s][m]["summary"]
            if x["success"] < x["feasible"]:
                short.append(f"{s} ({m}): {x['success']}/{x['feasible']}, failed {', '.join(x['failed'][:8])}")
    if short:
        notes.append("* Success shortfalls: " + "; ".join(short) + ".")
    notes.append("* All numbers above are produced by the same code path (`research.evaluate`) that `metric-planner "
                 "eval` uses; the suites were generated before training (seeded commands in their headers) and not "
                 "changed afterwards; the recipe was tuned on the validation splits only.")
    return notes
