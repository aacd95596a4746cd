"""The ``uvs`` command line.

uvs scenarios                       list the built-in scenarios
uvs config show NAME|--config FILE  print a scenario's full TOML (defaults included)
uvs run NAME|--config FILE [--plant pybullet|rust] [--duration S] [--metrics PATH]
        [--save PATH.rrd | --viewer spawn | --serve] [--set section.key=value ...]
uvs demo [--duration S] [--save PATH.rrd]
uvs sweep ENVELOPE|NAME --n N --seed S --out RESULTS.parquet [--controllers leite,ibvs]
        [--plant rust|pybullet] [--backend local|ray] [--workers W]
uvs sweep-report RESULTS.parquet --out DIR
uvs identify [LOG.parquet | --excite rust|pybullet] [--scenario NAME] [--out ID.json] [...]
"""

from __future__ import annotations

import argparse
import json
import sys
import tomllib
from pathlib import Path

from uvs import scenarios

DEMO_SCENARIO = scenarios.DEMO_SCENARIO
DEMO_DURATION_S = scenarios.DEMO_DURATION_S


def _override(assignments: list[str]) -> dict:
    """``section.key=value`` pairs (values parsed as TOML) as a nested dict."""
    out: dict = {}
    for item in assignments:
        if "=" not in item:
            raise ValueError(f"--set: expected section.key=value, got {item!r}")
        key, raw = item.split("=", 1)
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw
        node = out
        parts = key.strip().split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = value
    return out


def _scenario(args) -> dict:
    if args.config is not None and args.name is not None:
        raise ValueError("give a scenario NAME or --config FILE, not both")
    source = args.config if args.config is not None else args.name
    if source is None:
        raise ValueError("give a scenario NAME or --config FILE (see `uvs scenarios`)")
    return scenarios.load(source, _override(getattr(args, "set", None) or []))


def _print_metrics(metrics: dict) -> None:
    keys = ("rms_px_last", "max_px_last", "area_err_rel_last", "max_abs_torque", "steps")
    keys += ("frames", "frames_lost", "wall_s", "realtime_factor")
    for k in keys:
        if k in metrics:
            v = metrics[k]
            print(f"  {k:<20} {v:.4g}" if isinstance(v, float) else f"  {k:<20} {v}")


def _write_metrics(metrics: dict, path: str | None) -> None:
    if path:
        Path(path).write_text(json.dumps(metrics, indent=2, sort_keys=True) + "\n")
        print(f"metrics written to {path}")


def cmd_scenarios(_args) -> int:
    for name in scenarios.names():
        sc = scenarios.load(name)
        first = " ".join(sc.get("description", "").split())
        print(f"{name:<20} {sc['controller']['kind']:<9} {first[:90]}")
    return 0


def cmd_config_show(args) -> int:
    print(scenarios.to_toml(_scenario(args)), end="")
    return 0


def _run(sc: dict, args, *, plant: str) -> dict:
    if plant == "rust":
        from uvs.control import run_rust

        _, metrics = run_rust(sc, args.duration)
    else:
        from uvs.lab import run_pybullet

        metrics = run_pybullet(
            sc,
            duration=args.duration,
            viewer=getattr(args, "viewer", None),
            serve=getattr(args, "serve", False),
            save=getattr(args, "save", None),
            progress=not getattr(args, "quiet", False),
        )
    metrics = {"scenario": sc["name"], "plant": plant, **metrics}
    return metrics


def cmd_run(args) -> int:
    sc = _scenario(args)
    metrics = _run(sc, args, plant=args.plant)
    if args.plant == "rust" or args.quiet:  # the lab prints its own summary with its progress
        print(f"{sc['name']} on the {args.plant} plant:")
        _print_metrics(metrics)
    _write_metrics(metrics, args.metrics)
    return 0


def cmd_demo(args) -> int:
    sc = scenarios.load(DEMO_SCENARIO)
    if args.duration is None:
        args.duration = DEMO_DURATION_S
    if args.save is None and args.viewer is None and not args.serve:
        args.save = "uvs-demo.rrd"
    metrics = _run(sc, args, plant="pybullet")
    if args.quiet:  # otherwise the lab has printed its summary and the recording's path
        print(f"uvs demo: {sc['name']} in PyBullet ({args.duration:g} s of simulated time)")
        _print_metrics(metrics)
        if metrics.get("recording"):
            rec = metrics["recording"]
            print(f"recording: {rec}  (open it with: rerun {rec})")
    _write_metrics(metrics, args.metrics)
    return 0


# --- sweeps (docs/sweeps.md) ------------------------------------------------------------------


def cmd_sweep(args) -> int:
    from uvs.sweep import sweep

    try:
        s = sweep(
            args.envelope,
            n=args.n,
            seed=args.seed,
            out=args.out,
            controllers=args.controllers,
            plant=args.plant,
            backend=args.backend,
            workers=args.workers,
            batch_size=args.batch_size,
            progress=not args.quiet,
        )
    except KeyboardInterrupt as exc:
        s = exc.args[0] if exc.args and isinstance(exc.args[0], dict) else None
        kept = f"{s['ran']} runs finished this time" if s else "finished runs"
        print(
            f"uvs sweep: interrupted; {kept} kept in {args.out} — run the same command "
            "again to resume",
            file=sys.stderr,
        )
        return 130
    rej = ", ".join(f"{k} {v}" for k, v in s["rejected"].items()) or "none"
    print(f"{s['draws']} draws: {s['accepted']} accepted, rejected: {rej}")
    rate = 60.0 * s["ran"] / s["wall_s"] if s["wall_s"] > 0 else float("nan")
    print(
        f"{s['ran']} runs in {s['wall_s']:.1f} s ({rate:.0f} runs/min), "
        f"{s['skipped']} already done; results in {s['out']}"
    )
    if s["exhausted"]:
        print(
            f"uvs sweep: warning: only {s['accepted']} of {args.n} draws accepted within the "
            "attempt limit",
            file=sys.stderr,
        )
    return 0


def cmd_sweep_report(args) -> int:
    from uvs.sweep import report

    md = report(args.results, args.out)
    print(f"report written to {md}")
    return 0


def _sweep_parsers(sub) -> None:
    w = sub.add_parser("sweep", help="randomised closed loops over an envelope, to Parquet")
    w.add_argument("envelope", help="an envelope TOML file or a built-in scenario name")
    w.add_argument("--n", type=int, required=True, help="accepted draws")
    w.add_argument("--seed", type=int, required=True)
    w.add_argument("--out", required=True, help="results .parquet (re-use it to resume)")
    w.add_argument(
        "--controllers",
        help="comma-separated: leite, wang-liu, ibvs (default: the base scenario's)",
    )
    w.add_argument("--plant", choices=["rust", "pybullet"], default="rust")
    w.add_argument("--backend", choices=["local", "ray"], default="local")
    w.add_argument("--workers", type=int, help="local threads/processes (default: cores)")
    w.add_argument("--batch-size", type=int, help="runs per batch / Ray task")
    w.add_argument("--quiet", action="store_true", help="no progress bar")
    w.set_defaults(func=cmd_sweep)
    rp = sub.add_parser("sweep-report", help="Markdown summary and plots of sweep results")
    rp.add_argument("results", help="a results .parquet written by uvs sweep")
    rp.add_argument("--out", required=True, help="directory for report.md and the PNGs")
    rp.set_defaults(func=cmd_sweep_report)


def cmd_identify(args) -> int:
    """Offline identification: from a Parquet log, or from an exciting trajectory run first
    (``--excite``); with ``--scenario``, compared with that scenario's adaptive estimate."""
    import numpy as np

    from uvs import identification as ident

    if (args.log is None) == (args.excite is None):
        raise ValueError("give a LOG.parquet or --excite rust|pybullet (one of the two)")
    meta = {}
    if args.log is not None:
        logs, meta = ident.read_parquet(args.log)
    else:
        traj = ident.design_excitation(period_s=args.period, seed=args.seed)
        print(f"exciting trajectory: cond {traj.cond:.4g} (random start {traj.cond_initial:.4g})")
        if args.excite == "rust":
            logs = ident.run_excitation_rust(traj, duration=args.duration)
        else:
            logs = ident.run_excitation_pybullet(traj, duration=args.duration)
        from uvs.robots import gen3_robot

        meta = {"source": f"excitation on the {args.excite} plant", "trajectory": traj.to_dict()}
        meta["phi_true"] = gen3_robot(reduced=True).parameters().tolist()
    if args.scenario is not None:
        run = ident.run_adaptive(args.scenario, args.scenario_duration)
        if run["phi_hat"].size == 0:
            raise ValueError(f"--scenario: {args.scenario} adapts no dynamic parameters")
        logs = {**logs, "phi_t": run["phi_t"], "phi_hat": run["phi_hat"]}
        meta["scenario"] = args.scenario
    if args.save_log:
        ident.write_parquet(logs, args.save_log, meta)
        print(f"log written to {args.save_log}")
    res = ident.identify(
        logs,
        friction=args.friction,
        cutoff_hz=args.cutoff,
        stride=args.stride,
        holdout=args.holdout,
        ridge=args.ridge,
        params_true=meta.get("phi_true"),
    )
    print(f"{res.rank} base parameters, cond {res.cond:.4g} (column-scaled {res.cond_scaled:.4g})")
    print(f"  held-out torque error {res.holdout_error_total:.3%} ({res.n_holdout} samples)")
    if res.beta_true is not None:
        floor = 1e-3 * np.max(np.abs(res.beta_true))
        rel = np.abs(res.beta - res.beta_true) / np.maximum(np.abs(res.beta_true), floor)
        print(f"  largest relative error vs the log's phi_true {rel.max():.3g}")
    if res.adaptive is not None:
        a = res.adaptive
        print(
            f"  adaptive φ̂ ({meta.get('scenario', 'from the log')}): "
            f"{a['relative_distance']:.3g} relative distance"
            f" in base parameters, held-out torque error {a['holdout_error_total']:.3%}"
        )
    out = res.to_dict()
    out["source"] = str(args.log) if args.log else meta.get("source")
    if args.out:
        Path(args.out).write_text(json.dumps(out, indent=2) + "\n")
        print(f"identification written to {args.out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="uvs", description="Uncalibrated visual servoing.")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("scenarios", help="list the built-in scenarios")
    s.set_defaults(func=cmd_scenarios)

    c = sub.add_parser("config", help="scenario files")
    csub = c.add_subparsers(dest="config_command", required=True)
    show = csub.add_parser("show", help="print a scenario's full TOML")
    show.add_argument("name", nargs="?")
    show.add_argument("--config", help="a scenario TOML file")
    show.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE")
    show.set_defaults(func=cmd_config_show)

    def viewer_args(q):
        q.add_argument("--save", metavar="PATH.rrd", help="record to a Rerun file")
        q.add_argument("--viewer", choices=["spawn"], help="open a live Rerun viewer")
        q.add_argument("--serve", action="store_true", help="serve the web viewer on 127.0.0.1")
        q.add_argument("--metrics", metavar="PATH", help="write the JSON summary here")
        q.add_argument("--quiet", action="store_true", help="no progress line")

    r = sub.add_parser("run", help="run a scenario")
    r.add_argument("name", nargs="?")
    r.add_argument("--config", help="a scenario TOML file")
    r.add_argument("--plant", choices=["pybullet", "rust"], default="pybullet")
    r.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    r.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", help="override")
    viewer_args(r)
    r.set_defaults(func=cmd_run)

    d = sub.add_parser("demo", help="the default experiment in PyBullet, recorded for Rerun")
    d.add_argument("--duration", type=float, help=f"simulated seconds (default {DEMO_DURATION_S})")
    viewer_args(d)
    d.set_defaults(func=cmd_demo)

    _sweep_parsers(sub)

    i = sub.add_parser("identify", help="identify the dynamic parameters from a logged trajectory")
    i.add_argument("log", nargs="?", help="a Parquet log (t, q_i, dq_i, tau_i [, phi_hat_k])")
    i.add_argument("--excite", choices=["rust", "pybullet"], help="run an exciting trajectory")
    i.add_argument("--duration", type=float, default=20.0, help="excitation length (s)")
    i.add_argument("--period", type=float, default=10.0, help="excitation period (s)")
    i.add_argument("--seed", type=int, default=7, help="seed of the excitation design")
    i.add_argument("--scenario", help="compare with this scenario's adaptive estimate")
    i.add_argument("--scenario-duration", type=float, help="length of the adaptive run (s)")
    i.add_argument("--save-log", metavar="PATH.parquet", help="write the log used")
    i.add_argument("--out", metavar="ID.json", help="write the identification here")
    i.add_argument("--friction", default="viscous", choices=["none", "viscous", "viscous+coulomb"])
    i.add_argument("--cutoff", type=float, help="zero-phase low-pass cut-off (Hz)")
    i.add_argument("--stride", type=int, default=1, help="use every STRIDE-th sample")
    i.add_argument("--holdout", type=float, default=0.3, help="fraction held out (end of log)")
    i.add_argument("--ridge", type=float, default=0.0, help="ridge weight toward the URDF")
    i.set_defaults(func=cmd_identify)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ValueError as exc:
        print(f"uvs: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
