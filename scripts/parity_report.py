"""Report of scripts/bench_parity.sh: famjoco against its reference, side by side.

  parity_report.py summarize OUT/METHOD --method M --ref NAME --steps N --seeds S --store DIR
      reads famjoco's records (OUT/METHOD/famjoco/records/*.json, each with its learning
      curve `train_curve`) and the reference's per-seed JSON lines (OUT/METHOD/ref-sK.json,
      each with "curve"), prints and writes OUT/METHOD/parity.md, and stores the summary —
      per-seed final returns and binned learning curves of both sides — as DIR/METHOD.json
      (committed: the README's tables and charts are made from these files), with the
      mean training-episode return of every seed over five windows of env-steps (the
      episodes ending in the N/15 steps before N/5, 2N/5, …, N);
  parity_report.py chart DIR --png FILE
      draws every DIR/*.json as one panel: the training-episode return over env-steps,
      mean over seeds with the seeds' range shaded, both sides in one panel, and the final
      deterministic evaluation (mean and 95 % bootstrap interval) at the end.

Learning curves are training-episode returns (the exploring policy, raw rewards), binned
by the env-step at which each episode ended: a bin's value is the mean of the episodes
that ended in it (an empty bin repeats the last value; none before the first episode).
"""
import argparse
import glob
import json
import math
import pathlib
import statistics
import sys

import numpy as np

BINS = 100


def bootstrap(values, reps=10_000, seed=0):
    """95 % percentile bootstrap interval of the mean over seeds."""
    v = np.asarray(values, dtype=float)
    rng = np.random.default_rng(seed)
    means = v[rng.integers(0, len(v), (reps, len(v)))].mean(axis=1)
    return [float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))]


def binned(curve, steps, bins=BINS):
    """The curve's mean return per bin of env-steps (see the module's docstring)."""
    width = steps / bins
    sums, counts = [0.0] * bins, [0] * bins
    for t, r in curve:
        b = min(int((t - 1) // width), bins - 1)
        sums[b] += r
        counts[b] += 1
    out, last = [], None
    for s, n in zip(sums, counts):
        if n:
            last = s / n
        out.append(last)
    return out


def windows(steps):
    """Five windows of env-steps, (start, end]: the N/15 steps before N/5, 2N/5, …, N."""
    w = steps / 15
    return [(q * steps / 5 - w, q * steps / 5) for q in range(1, 6)]


def window_means(curve, steps):
    """Mean return of the training episodes ending in each window (None if none did)."""
    out = []
    for lo, hi in windows(steps):
        r = [ret for t, ret in curve if lo < t <= hi]
        out.append(statistics.mean(r) if r else None)
    return out


def side(runs, steps):
    rets = [r["eval_mean"] for r in runs]
    return {
        "seeds": [r["seed"] for r in runs],
        "eval_mean": rets,
        "train_seconds": [r["seconds"] for r in runs],
        "mean": statistics.mean(rets),
        "sd": statistics.stdev(rets) if len(rets) > 1 else 0.0,
        "bootstrap95": bootstrap(rets),
        "curves": [binned(r["curve"], steps) for r in runs],
        "windows": [window_means(r["curve"], steps) for r in runs],
    }


def summarize(a):
    out = pathlib.Path(a.dir)
    fam = []
    for f in sorted(glob.glob(str(out / "famjoco" / "records" / "*.json"))):
        r = json.load(open(f))
        if r["status"] != "ok":
            sys.exit(f"parity: {f}: job status {r['status']} ({r.get('reason')})")
        if "train_curve" not in r:
            sys.exit(f"parity: {f} has no train_curve (written by an older famjoco): delete it and rerun")
        fam.append({"seed": r["seed"], "eval_mean": r["mean_return"], "seconds": r["train_seconds"], "curve": r["train_curve"]})
    refs = [json.load(open(out / f"ref-s{s}.json")) for s in range(a.seeds)]
    for s, r in enumerate(refs):
        if "curve" not in r:
            sys.exit(f"parity: {out}/ref-s{s}.json has no curve (written by an older script): delete it and rerun")
    fam.sort(key=lambda r: r["seed"])
    if [r["seed"] for r in fam] != list(range(a.seeds)):
        sys.exit(f"parity: famjoco records for seeds {[r['seed'] for r in fam]}, expected 0..{a.seeds - 1}")
    f, r = side(fam, a.steps), side(refs, a.steps)
    welch = (f["mean"] - r["mean"]) / math.sqrt(f["sd"] ** 2 / a.seeds + r["sd"] ** 2 / a.seeds) if a.seeds > 1 else float("nan")
    summary = {"method": a.method, "reference": a.ref, "task": a.task, "steps": a.steps, "bins": BINS,
               "famjoco": f, "ref": r, "welch_t": welch}
    n = lambda x: f"{x:,.0f}".replace(",", " ")
    rows = ["| | " + " | ".join(f"seed {s}" for s in range(a.seeds)) + " | mean ± sd | 95 % bootstrap | time per seed |",
            "|---|" + "---|" * (a.seeds + 3)]
    for name, sd in [(f"famjoco {a.method.upper()}", f), (a.ref, r)]:
        t = sd["train_seconds"]
        rows.append(f"| {name}, {a.task}, {n(a.steps)} steps | " + " | ".join(n(x) for x in sd["eval_mean"])
                    + f" | {n(sd['mean'])} ± {n(sd['sd'])} | [{n(sd['bootstrap95'][0])}, {n(sd['bootstrap95'][1])}]"
                    + f" | {n(min(t))}–{n(max(t))} s |")
    k = lambda x: "0" if x == 0 else f"{x / 1e3:.0f}k"
    wrows = [f"| training episodes ending in | famjoco seeds {', '.join(map(str, f['seeds']))} "
             f"| {a.ref} seeds {', '.join(map(str, r['seeds']))} |", "|---|---|---|"]
    for i, (lo, hi) in enumerate(windows(a.steps)):
        cell = lambda sd: ", ".join("—" if w[i] is None else n(w[i]) for w in sd["windows"])
        wrows.append(f"| {k(lo)}–{k(hi)} env-steps | {cell(f)} | {cell(r)} |")
    md = (f"{a.method.upper()}: {a.steps} env-steps, {a.seeds} seeds, final policy over 10 deterministic episodes; "
          f"Welch t = {welch:+.2f}\n\n" + "\n".join(rows) + "\n\nTraining-episode returns, mean per window:\n\n"
          + "\n".join(wrows) + "\n")
    (out / "parity.md").write_text(md)
    store = pathlib.Path(a.store)
    store.mkdir(parents=True, exist_ok=True)
    tmp = store / f".{a.method}.json.tmp"
    tmp.write_text(json.dumps(summary, indent=1) + "\n")
    tmp.replace(store / f"{a.method}.json")
    print(md)


def chart(a):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    order = {"ppo": 0, "sac": 1, "trpo": 2, "dqn": 3}
    runs = sorted((json.load(open(f)) for f in glob.glob(str(pathlib.Path(a.dir) / "*.json"))),
                  key=lambda s: order.get(s["method"], 9))
    if not runs:
        sys.exit(f"parity: no results in {a.dir}")
    # Two panels a row: four stay readable at the README's width.
    cols = min(2, len(runs))
    rows = math.ceil(len(runs) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.6 * cols, 3.9 * rows), squeeze=False)
    for ax in axes.flat[len(runs):]:
        ax.set_visible(False)
    for ax, s in zip(axes.flat, runs):
        width = s["steps"] / s["bins"]
        x = (np.arange(s["bins"]) + 0.5) * width
        for key, label, colour in [("famjoco", "famjoco", "tab:blue"), ("ref", s["reference"], "tab:orange")]:
            sd = s[key]
            c = np.array([[np.nan if v is None else v for v in cur] for cur in sd["curves"]], dtype=float)
            ok = ~np.isnan(c).any(axis=0)
            ax.plot(x[ok], c[:, ok].mean(axis=0), color=colour, label=f"{label} ({len(sd['curves'])} seeds)")
            ax.fill_between(x[ok], c[:, ok].min(axis=0), c[:, ok].max(axis=0), color=colour, alpha=0.2, lw=0)
            lo, hi = sd["bootstrap95"]
            at = s["steps"] * (1.02 if key == "famjoco" else 1.05)
            ax.errorbar([at], [sd["mean"]], yerr=[[sd["mean"] - lo], [hi - sd["mean"]]], fmt="D", color=colour,
                        ms=4, capsize=3)
        ax.set_title(f"{s['method'].upper()} — {s['task']}", fontsize=10)
        ax.set_xlabel("env-steps")
        ax.set_ylabel("training episode return")
        # The unit is bound now: the formatter runs at savefig, after the loop.
        ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(
            lambda v, _, mega=s["steps"] >= 1_000_000: "0" if v == 0 else f"{v / 1e6:g}M" if mega else f"{v / 1e3:g}k"))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(a.png, dpi=90)
    print(f"parity: wrote {a.png}")


def main():
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("summarize")
    s.add_argument("dir")
    s.add_argument("--method", required=True)
    s.add_argument("--ref", required=True)
    s.add_argument("--task", required=True)
    s.add_argument("--steps", type=int, required=True)
    s.add_argument("--seeds", type=int, required=True)
    s.add_argument("--store", required=True)
    c = sub.add_parser("chart")
    c.add_argument("dir")
    c.add_argument("--png", required=True)
    a = p.parse_args()
    summarize(a) if a.cmd == "summarize" else chart(a)


if __name__ == "__main__":
    main()
