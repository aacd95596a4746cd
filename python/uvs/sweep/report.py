"""``uvs sweep-report``: a Markdown summary and PNG plots of a sweep's results.

Summary: draws and rejections by cause; per controller the success rate with its 95 % Wilson
interval, the median and 90th percentile of ``rms_px_last`` and the failures by cause; the
paired comparison of every two controllers on the same draws (both / one / neither succeed,
exact sign test on the discordant draws). Plots (matplotlib, Agg): success rate against each
drawn parameter, the distribution of ``rms_px_last``, and the paired ``rms_px_last`` scatter.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path

import numpy as np

from uvs.sweep.run import EVENT_NAMES, FAILURE_CAUSES

Z95 = 1.959963984540054


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion k / n (95 % by default)."""
    if n <= 0:
        return (0.0, 1.0)
    if not 0 <= k <= n:
        raise ValueError(f"k: expected 0 <= k <= n = {n}, got {k}")
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z / den * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return (max(0.0, centre - half), min(1.0, centre + half))


def _sign_test(b: int, c: int) -> float:
    """Two-sided exact binomial (McNemar) p-value of b vs c discordant pairs."""
    n = b + c
    if n == 0:
        return 1.0
    k = min(b, c)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2**n
    return min(1.0, 2 * tail)


def _load(path):
    from uvs.sweep.run import _METADATA_KEY, read_results

    t = read_results(path)
    if t is None:
        raise ValueError(f"results: no such file {str(path)!r}")
    meta = json.loads((t.schema.metadata or {}).get(_METADATA_KEY, b"{}"))
    cols = {c: t.column(c).to_pylist() for c in t.column_names}
    return cols, meta, t.num_rows


def _fmt(x: float) -> str:
    if x is None or not math.isfinite(x):
        return "—"
    return f"{x:.3g}"


def report(results: str | Path, out: str | Path) -> Path:
    """Writes ``out/report.md`` and the PNG plots for the results file; returns the Markdown
    path."""
    cols, meta, nrows = _load(results)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    status = cols["status"]
    ctl = cols["controller"]
    draw = cols["draw_id"]
    kinds = sorted({c for c in ctl if c is not None})
    rej = Counter(cols["cause"][i] for i in range(nrows) if status[i] == "rejected")
    draws = sorted(set(draw))
    accepted = sorted({draw[i] for i in range(nrows) if status[i] != "rejected"})
    params = [p for p in meta.get("params", []) if p in cols]

    lines = [f"# Sweep report: `{meta.get('envelope', '?')}`", ""]
    lines += [
        f"Base scenario `{meta.get('base', '?')}`, plant `{meta.get('plant', '?')}`, "
        f"{meta.get('duration_s', '?')} s per run, seed {meta.get('seed', '?')}; "
        f"results `{Path(results).name}`.",
        "",
        f"Success: {meta.get('success', 'status ok, rms_px_last < 1 px, torques within limits')}.",
        "",
    ]
    if meta.get("unapplied"):
        lines += [
            "Drawn but **not applied** (the scenario schema lacks them; their columns are "
            "recorded but did not change the runs):",
            "",
        ]
        lines += [f"- {u}" for u in meta["unapplied"]] + [""]
    lines += ["## Draws", "", "| | count |", "|---|---|"]
    lines += [f"| draws | {len(draws)} |", f"| accepted | {len(accepted)} |"]
    for cause in sorted(rej):
        lines.append(f"| rejected: {cause} | {rej[cause]} |")
    lines.append("")

    rms = np.array(
        [np.nan if v is None else v for v in cols.get("rms_px_last", [None] * nrows)], dtype=float
    )
    succ = [bool(v) for v in cols["success"]]
    per: dict[str, dict] = {}
    lines += [
        "## Success per controller",
        "",
        "| controller | runs | successes | rate | 95 % Wilson | errors | aborted "
        "| median rms_px_last | p90 rms_px_last | median wall (s) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    wall = np.array([np.nan if v is None else v for v in cols["wall_s"]], dtype=float)
    for k in kinds:
        idx = [i for i in range(nrows) if ctl[i] == k]
        n = len(idx)
        s = sum(succ[i] for i in idx)
        errors = sum(status[i] == "error" for i in idx)
        aborted = sum(status[i] == "aborted" for i in idx)
        r = rms[idx]
        r_ok = r[np.isfinite(r)]
        lo, hi = wilson_interval(s, n)
        med = float(np.median(r_ok)) if r_ok.size else math.nan
        p90 = float(np.percentile(r_ok, 90)) if r_ok.size else math.nan
        w = wall[idx]
        w = w[np.isfinite(w)]
        per[k] = {"idx": idx, "n": n, "s": s}
        lines.append(
            f"| {k} | {n} | {s} | {s / n:.1%} | [{lo:.1%}, {hi:.1%}] | {errors} | {aborted} "
            f"| {_fmt(med)} | {_fmt(p90)} "
            f"| {_fmt(float(np.median(w)) if w.size else math.nan)} |"
            if n
            else f"| {k} | 0 | — | — | — | — | — | — | — | — |"
        )
    lines += [
        "",
        "(errors: no metrics — the run could not start or panicked; aborted: stopped mid-run by "
        "an error, with the metrics up to it. rms_px_last over the runs that reached their last "
        "20 %.)",
        "",
    ]

    lines += [
        "## Failures by cause",
        "",
        "| cause | " + " | ".join(kinds) + " |",
        "|---" * (len(kinds) + 1) + "|",
    ]
    # a run can fail on several criteria: each of its causes is counted
    causes = Counter(
        (c.strip(), ctl[i])
        for i in range(nrows)
        if status[i] != "rejected" and not succ[i]
        for c in (cols["cause"][i] or "unknown").split(",")
    )
    order = {name: i for i, (name, _) in enumerate(FAILURE_CAUSES)}
    for cause in sorted({c for c, _ in causes}, key=lambda c: (order.get(c, len(order)), c)):
        lines.append(f"| {cause} | " + " | ".join(str(causes[(cause, k)]) for k in kinds) + " |")
    lines += [
        "",
        "(A run failing several criteria counts under each. error: no metrics; aborted: stopped "
        "mid-run by an error; rms: rms_px_last at or above the scenario's success.rms_px_max; "
        "torque limits; joint position limits (a joint beyond [lower, upper]); joint velocity "
        "limits (|dq| above the URDF velocity).)",
    ]
    ev_cols = [f"events.{e}" for e in EVENT_NAMES if f"events.{e}" in cols]
    if ev_cols:
        lines += [
            "",
            "## Controller events",
            "",
            "Mean count per run (runs with at least one) over the runs with metrics:",
            "",
            "| event | " + " | ".join(kinds) + " |",
            "|---" * (len(kinds) + 1) + "|",
        ]
        for c in ev_cols:
            cells = []
            for k in kinds:
                v = [cols[c][i] for i in range(nrows) if ctl[i] == k and cols[c][i] is not None]
                cells.append(f"{np.mean(v):.4g} ({sum(x > 0 for x in v)})" if v else "—")
            lines.append(f"| {c[7:]} | " + " | ".join(cells) + " |")
    msgs = Counter(
        (ctl[i], cols["error"][i]) for i in range(nrows) if status[i] in ("error", "aborted")
    )
    if msgs:
        lines += [
            "",
            "Most frequent error messages:",
            "",
            "| controller | runs | message |",
            "|---|---|---|",
        ]
        for (k, m), c in msgs.most_common(8):
            m = (m or "").replace("|", "\\|").replace("\n", " ")
            lines.append(f"| {k} | {c} | `{m[:160]}` |")
    lines.append("")

    by_key = {(draw[i], ctl[i]): i for i in range(nrows) if ctl[i] is not None}
    pairs = [(a, b) for i, a in enumerate(kinds) for b in kinds[i + 1 :]]
    if pairs:
        lines += [
            "## Paired comparison (same draws)",
            "",
            "| A | B | paired draws | both succeed | only A | only B | neither | sign test p |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for a, b in pairs:
            common = [d for d in accepted if (d, a) in by_key and (d, b) in by_key]
            sa = [succ[by_key[(d, a)]] for d in common]
            sb = [succ[by_key[(d, b)]] for d in common]
            both = sum(x and y for x, y in zip(sa, sb, strict=True))
            oa = sum(x and not y for x, y in zip(sa, sb, strict=True))
            ob = sum(y and not x for x, y in zip(sa, sb, strict=True))
            nei = len(common) - both - oa - ob
            lines.append(
                f"| {a} | {b} | {len(common)} | {both} | {oa} | {ob} | {nei} | "
                f"{_sign_test(oa, ob):.3g} |"
            )
        lines.append("")

    plots = _plots(out, cols, meta, nrows, kinds, params, rms, succ, by_key, pairs, accepted)
    if plots:
        lines += ["## Plots", ""]
        for title, name in plots:
            lines += [f"### {title}", "", f"![{title}]({name})", ""]
    md = out / "report.md"
    md.write_text("\n".join(lines).rstrip() + "\n")
    return md


def _plots(out, cols, meta, nrows, kinds, params, rms, succ, by_key, pairs, accepted):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    made = []
    numeric = []
    for p in params:
        vals = cols[p]
        if all(v is None or isinstance(v, int | float) and not isinstance(v, bool) for v in vals):
            numeric.append(p)
    if numeric and kinds:
        nc = min(3, len(numeric))
        nr = math.ceil(len(numeric) / nc)
        fig, axes = plt.subplots(nr, nc, figsize=(4.2 * nc, 3.0 * nr), squeeze=False)
        for ax, p in zip(axes.flat, numeric, strict=False):
            for k in kinds:
                idx = [i for i in range(nrows) if cols["controller"][i] == k]
                x = np.array([np.nan if cols[p][i] is None else cols[p][i] for i in idx], float)
                y = np.array([succ[i] for i in idx])
                m = np.isfinite(x)
                x, y = x[m], y[m]
                if x.size < 2:
                    continue
                edges = np.unique(np.quantile(x, np.linspace(0, 1, 9)))
                if edges.size < 2:
                    continue
                b = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, edges.size - 2)
                cx, rate, lo, hi = [], [], [], []
                for j in range(edges.size - 1):
                    sel = b == j
                    nn = int(sel.sum())
                    if nn == 0:
                        continue
                    kk = int(y[sel].sum())
                    w = wilson_interval(kk, nn)
                    cx.append(float(x[sel].mean()))
                    rate.append(kk / nn)
                    lo.append(max(0.0, kk / nn - w[0]))
                    hi.append(max(0.0, w[1] - kk / nn))
                ax.errorbar(cx, rate, yerr=[lo, hi], marker="o", ms=3, capsize=2, label=k)
            off = p in meta.get("unapplied_columns", [])
            ax.set_title(p + (" (drawn, not applied)" if off else ""), fontsize=9)
            ax.set_ylim(-0.02, 1.02)
            ax.set_ylabel("success rate", fontsize=8)
            ax.tick_params(labelsize=7)
        for ax in list(axes.flat)[len(numeric) :]:
            ax.axis("off")
        axes.flat[0].legend(fontsize=7)
        fig.suptitle(
            "Success rate against each drawn parameter (8 quantile bins, 95 % Wilson)", fontsize=10
        )
        fig.tight_layout(rect=(0, 0, 1, 0.97))
        fig.savefig(out / "success_vs_params.png", dpi=90)
        plt.close(fig)
        made.append(("Success rate against each drawn parameter", "success_vs_params.png"))

    if kinds:
        fig, ax = plt.subplots(figsize=(6, 4))
        for k in kinds:
            idx = [i for i in range(nrows) if cols["controller"][i] == k]
            r = rms[idx]
            r = np.where(np.isfinite(r), r, np.inf)
            r = np.sort(np.maximum(r, 1e-4))
            if r.size:
                ax.step(
                    r, np.arange(1, r.size + 1) / r.size, where="post", label=f"{k} (n={r.size})"
                )
        ax.axvline(1.0, color="k", lw=0.8, ls="--")
        ax.set_xscale("log")
        ax.set_xlabel("rms_px_last (px; errors never reach the curve's top)")
        ax.set_ylabel("fraction of runs ≤ x")
        ax.set_ylim(0, 1)
        ax.legend(fontsize=8)
        ax.set_title("Distribution of the final image error")
        fig.tight_layout()
        fig.savefig(out / "rms_distribution.png", dpi=90)
        plt.close(fig)
        made.append(("Distribution of rms_px_last", "rms_distribution.png"))

    for a, b in pairs:
        common = [d for d in accepted if (d, a) in by_key and (d, b) in by_key]
        if not common:
            continue
        xa = np.array([rms[by_key[(d, a)]] for d in common])
        xb = np.array([rms[by_key[(d, b)]] for d in common])
        big = 1e4
        xa = np.where(np.isfinite(xa), np.maximum(xa, 1e-4), big)
        xb = np.where(np.isfinite(xb), np.maximum(xb, 1e-4), big)
        fig, ax = plt.subplots(figsize=(4.8, 4.5))
        ax.scatter(xa, xb, s=6, alpha=0.6)
        lim = [1e-4, big * 1.5]
        ax.plot(lim, lim, "k-", lw=0.6)
        ax.axvline(1.0, color="grey", lw=0.6, ls="--")
        ax.axhline(1.0, color="grey", lw=0.6, ls="--")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(f"{a}: rms_px_last (errors at {big:g})")
        ax.set_ylabel(f"{b}: rms_px_last")
        ax.set_title(f"Paired draws: {a} vs {b}")
        fig.tight_layout()
        name = f"paired_{a}_vs_{b}.png"
        fig.savefig(out / name, dpi=90)
        plt.close(fig)
        made.append((f"Paired comparison: {a} vs {b}", name))
    return made
