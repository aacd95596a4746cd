"""The ``uvs`` command line.

uvs --version
uvs scenarios                       list the built-in scenarios
uvs config show NAME|--config FILE  print a scenario's full TOML (defaults included)
uvs run NAME|--config FILE [--plant pybullet|rust] [--duration S] [--set section.key=value ...]
        [--metrics PATH.json] [--logs PATH.parquet] [--json] [--quiet]
        [--full-frame] [--scene-window] [--render-worker none|process]
        [--save PATH.rrd | --viewer spawn | --serve [--grpc-port N] [--web-port N]]
uvs demo [--duration S] [--save PATH.rrd] ...     (the same options as run, PyBullet plant)
uvs plot RUN.parquet --out DIR      the figures of a run (PNG)
uvs sweep ENVELOPE|NAME --n N --seed S --out RESULTS.parquet [--controllers leite,ibvs]
        [--plant rust|pybullet] [--backend local|ray] [--workers W]
uvs sweep-report RESULTS.parquet --out DIR
uvs identify [LOG.parquet | --excite rust|pybullet] [--scenario NAME] [--out ID.json] [...]

Conventions: results (the summary, or with ``--json`` the metrics as JSON) go to stdout;
progress, diagnostics and errors to stderr. Errors are one line, ``uvs: error: ...``, exit 2.
``uvs run`` and ``uvs demo`` exit 0 when the run meets the scenario's ``[success]`` criterion and
1 when it does not (the summary's last line says why: every failed criterion, or the error that
stopped the run).
Output paths are checked before a run starts. Ctrl-C stops a run on either plant: exit 130, no
traceback, and the partial results (the summary, ``--json``, ``--metrics``, ``--logs`` and
``--save`` of what was simulated, ``success`` false, ``interrupted`` true). A PyBullet run stops
within a control step, a Rust-plant run within one chunk of about 0.1 s of wall time.
``--viewer`` and ``--serve`` need the PyBullet plant (a Rust-plant run is over before a viewer
could show it); ``--save`` works on both (a Rust-plant recording holds its logged time series
and the moving arm).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
import tomllib
from pathlib import Path

from uvs import scenarios

DEMO_SCENARIO = scenarios.DEMO_SCENARIO
DEMO_DURATION_S = scenarios.DEMO_DURATION_S

#: Exit status after Ctrl-C (128 + SIGINT), the shell convention.
EXIT_INTERRUPTED = 130
#: Exit status of a run that finished but does not meet its scenario's success criterion.
EXIT_FAILED = 1


class _Interrupted(Exception):
    """A run ended by Ctrl-C (its partial results, if any, have been written)."""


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


def _check_output(path: str | None, option: str, suffixes: tuple[str, ...] = ()) -> None:
    """Refuse an output path that cannot be written, before anything runs."""
    if path is None:
        return
    p = Path(path)
    if str(path) == "" or p.is_dir() or str(path).endswith(os.sep):
        raise ValueError(f"{option}: {path!r} is a directory, expected a file path")
    parent = p.parent
    if not parent.is_dir():
        raise ValueError(f"{option}: directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"{option}: directory {str(parent)!r} is not writable")
    if p.exists() and not os.access(p, os.W_OK):
        raise ValueError(f"{option}: {path!r} is not writable")
    if suffixes and p.suffix.lower() not in suffixes:
        raise ValueError(f"{option}: expected a {' or '.join(suffixes)} file, got {path!r}")


def _fmt(v) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


#: The summary printed for a run on either plant (key, label).
SUMMARY_KEYS = (
    ("rms_px_last", "image error rms, last 20 % (px)"),
    ("max_px_last", "image error max, last 20 % (px)"),
    ("area_err_rel_last", "area error max, last 20 % (rel.)"),
    ("max_abs_torque", "max |tau| (N·m)"),
    ("torque_within_limits", "torque within limits"),
    ("joints_within_limits", "joints within their position and velocity limits"),
    ("min_joint_margin", "closest approach to a joint limit (rad)"),
    ("steps", "control periods run"),
    ("aborted_at_s", "the run stopped early (an error or Ctrl-C) at (s)"),
    ("frames", "camera frames"),
    ("frames_lost", "frames without the marker"),
    ("frames_dropped", "frames dropped by the camera"),
    ("wall_s", "wall time (s)"),
    ("realtime_factor", "real-time factor"),
)


#: The image metrics, left out of the summary of a joint-space law (joint-tracking).
_IMAGE_KEYS = ("rms_px_last", "max_px_last", "area_err_rel_last", "frames_lost")

#: The tracking metrics of a joint-space law.
JOINT_SPACE_KEYS = (
    ("joint_rms_last", "joint tracking error rms, last 20 % (rad)"),
    ("joint_max_last", "joint tracking error max, last 20 % (rad)"),
)


def _summary(metrics: dict) -> str:
    head = f"{metrics['scenario']} on the {metrics['plant']} plant"
    if metrics.get("interrupted"):
        head += f", {metrics['simulated_s']:.3f} s"
        if metrics.get("duration_s") is not None:
            head += f" of {metrics['duration_s']:g} s"
        head += " simulated (interrupted: partial results)"
    elif metrics.get("duration_s") is not None:
        head += f", {metrics['duration_s']:g} s simulated"
    lines = [head + ":"]
    keys = SUMMARY_KEYS
    if metrics.get("joint_space"):  # a joint-space law: its tracking error, no image metrics
        keys = JOINT_SPACE_KEYS + tuple((k, lbl) for k, lbl in SUMMARY_KEYS if k not in _IMAGE_KEYS)
    for k, label in keys:  # key (as in --json / --metrics), value, meaning
        if k in metrics:
            lines.append(f"  {k:<22} {_fmt(metrics[k]):<10}  {label}")
    events = {k[7:]: v for k, v in metrics.items() if k.startswith("events.") and v}
    if events:
        lines.append("  events                 " + ", ".join(f"{k} {v}" for k, v in events.items()))
    for key in ("metrics_path", "logs_path", "recording"):
        if metrics.get(key):
            extra = f"  (open it with: rerun {metrics[key]})" if key == "recording" else ""
            lines.append(f"  {key:<22} {metrics[key]}{extra}")
    lines.append(f"  {'success':<22} {_verdict(metrics)}")
    return "\n".join(lines)


def _verdict(metrics: dict) -> str:
    if metrics.get("success"):
        return "yes"
    return f"NO: {metrics.get('failure_reason') or 'no verdict'}"


def _exit_status(metrics: dict) -> int:
    return 0 if metrics.get("success") else EXIT_FAILED


def _json_safe(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_safe(v) for v in x]
    return x


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(_json_safe(data), indent=2, sort_keys=True) + "\n")
    os.replace(tmp, path)


@contextlib.contextmanager
def _stdout_to_stderr():
    """Send what C code prints on fd 1 (pybullet's banner) to stderr: stdout is for results."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def _rust_recording(path: str, sc: dict):
    """The Rerun recording of a Rust-plant run, opened before the run (so that Ctrl-C only has to
    close it): the static scene now, the logs (`Dashboard.log_logs`: the dashboard's time series
    and the moving arm) when the run returns."""
    from uvs.robots.urdf_tools import lab_urdf
    from uvs.viz import Dashboard

    dash = Dashboard("save", path)
    dash.log_robot_model(lab_urdf(sc["robot"])[0])
    dash.log_event(0.0, f"{sc['name']}: {sc['controller']['kind']} controller, Rust plant")
    dash.flush()
    return dash


def _run(sc: dict, args, *, plant: str) -> dict:
    """Run, write the requested outputs, return the metrics (raises _Interrupted after writing
    the partial outputs if Ctrl-C ended the run)."""
    duration = args.duration
    scenarios.run_steps(sc, duration)  # bounded, with one clear line, before anything starts
    logs = None
    interrupted = False
    if plant == "rust":
        from uvs.control import RunInterrupted, run_rust

        dash = _rust_recording(args.save, sc) if args.save else None
        try:
            logs, metrics = run_rust(sc, duration)
        except RunInterrupted as stop:  # Ctrl-C: the results of what was simulated
            logs, metrics = stop.logs, stop.metrics
            interrupted = True
        except BaseException:
            if dash is not None:
                dash.close()
            raise
        metrics = dict(metrics)
        metrics["duration_s"] = duration if duration is not None else sc["duration_s"]
        if dash is not None:
            with dash:
                joints = sc["robot"].get("active_joints")
                dash.log_logs(logs, kind=sc["controller"]["kind"], joints=joints)
                if interrupted:
                    dash.log_event(metrics["aborted_at_s"], "interrupted (Ctrl-C)", level="WARN")
            metrics["recording"] = args.save
    else:
        with _stdout_to_stderr():
            from uvs.lab import run_pybullet

            logs, metrics = run_pybullet(
                sc,
                duration=duration,
                viewer=args.viewer,
                serve=args.serve,
                save=args.save,
                progress=not args.quiet,
                summary=False,
                with_logs=True,
                grpc_port=args.grpc_port,
                web_port=args.web_port,
                render_window=not args.full_frame,
                detect_window=not args.full_frame,
                marker_window=not args.scene_window,
                worker=args.render_worker,
            )
        interrupted = bool(metrics.get("interrupted"))
    metrics = {"scenario": sc["name"], "plant": plant, **metrics}
    metrics["simulated_s"] = metrics["steps"] * float(sc.get("dt", 1e-3))
    if args.logs:
        from uvs.results import save_logs

        save_logs(args.logs, logs, scenario=sc, metrics=_json_safe(metrics), plant=plant)
        metrics["logs_path"] = args.logs
    if args.metrics:
        metrics["metrics_path"] = args.metrics
        _write_json(Path(args.metrics), metrics)
    if args.json:
        print(json.dumps(_json_safe(metrics), indent=2, sort_keys=True))
        if not metrics.get("success"):
            print(f"uvs: run failed: {metrics.get('failure_reason')}", file=sys.stderr)
    else:
        print(_summary(metrics))
    sys.stdout.flush()
    if interrupted:
        print(
            f"uvs: interrupted at t = {metrics['simulated_s']:.3f} s: partial results above",
            file=sys.stderr,
        )
        raise _Interrupted
    return metrics


def _check_run_args(args, plant: str) -> None:
    if plant == "rust":
        for opt, val in (("--viewer", args.viewer), ("--serve", args.serve)):
            if val:
                raise ValueError(
                    f"{opt}: needs the PyBullet plant (--plant pybullet); a Rust-plant run ends "
                    f"before a viewer could show it: record it with --save PATH.rrd instead"
                )
        for opt, val in (("--grpc-port", args.grpc_port), ("--web-port", args.web_port)):
            if val is not None:
                raise ValueError(f"{opt}: only with --serve")
        if args.full_frame or args.scene_window or args.render_worker != "none":
            opt = (
                "--full-frame"
                if args.full_frame
                else ("--scene-window" if args.scene_window else "--render-worker")
            )
            raise ValueError(f"{opt}: only for the PyBullet plant's camera (--plant pybullet)")
    elif (args.grpc_port is not None or args.web_port is not None) and not args.serve:
        raise ValueError("--grpc-port/--web-port: only with --serve")
    n_out = sum(bool(x) for x in (args.save, args.viewer, args.serve))
    if n_out > 1 and not (n_out == 2 and args.viewer and args.save):
        raise ValueError(
            "--save, --viewer and --serve: choose one (--viewer spawn may take --save)"
        )
    _check_output(args.save, "--save", (".rrd",))
    _check_output(args.metrics, "--metrics")
    _check_output(args.logs, "--logs", (".parquet",))
    if args.logs:
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise ValueError("--logs: needs pyarrow (pip install pyarrow)") from None


def cmd_scenarios(_args) -> int:
    for name in scenarios.names():
        sc = scenarios.load(name)
        first = " ".join(sc.get("description", "").split())
        print(f"{name:<20} {sc['controller']['kind']:<14} {first[:90]}")
    return 0


def cmd_config_show(args) -> int:
    print(scenarios.to_toml(_scenario(args)), end="")
    return 0


def cmd_run(args) -> int:
    sc = _scenario(args)
    _check_run_args(args, args.plant)
    return _exit_status(_run(sc, args, plant=args.plant))


def cmd_demo(args) -> int:
    sc = scenarios.load(DEMO_SCENARIO)
    if args.duration is None:
        args.duration = DEMO_DURATION_S
    if args.save is None and args.viewer is None and not args.serve:
        args.save = "uvs-demo.rrd"
    _check_run_args(args, "pybullet")
    return _exit_status(_run(sc, args, plant="pybullet"))


def cmd_plot(args) -> int:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise ValueError("plot: needs matplotlib (pip install 'uvs[plot]')") from None
    from uvs.plot import plot_file

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out: {args.out!r} exists and is not a directory")
    if not out.parent.is_dir():
        raise ValueError(f"--out: directory {str(out.parent)!r} does not exist")
    if not Path(args.logs).is_file():
        raise ValueError(f"logs: no such file {args.logs!r}")
    for p in plot_file(args.logs, out):
        print(p)
    return 0


def _version() -> str:
    from uvs import __version__

    return f"uvs {__version__}"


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
    # a `uvs run --logs` file names its scenario: identify that arm (default: the reduced Gen3)
    robot = ident.scenario_robot(meta["scenario_dict"]) if meta.get("scenario_dict") else None
    if robot is not None:
        print(f"arm of the run's scenario {meta.get('scenario')!r}: {robot.dof} joints")
    res = ident.identify(
        logs,
        robot,
        friction=args.friction,
        cutoff_hz=args.cutoff,
        stride=args.stride,
        holdout=args.holdout,
        ridge=args.ridge,
        params_true=(ident.true_parameters(meta, args.friction) if meta.get("phi_true") else None),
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
    p.add_argument("--version", action="version", version=_version())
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

    def run_args(q):
        q.add_argument("--save", metavar="PATH.rrd", help="record to a Rerun file")
        q.add_argument("--viewer", choices=["spawn"], help="open a live Rerun viewer (PyBullet)")
        q.add_argument(
            "--serve", action="store_true", help="serve the web viewer on 127.0.0.1 (PyBullet)"
        )
        q.add_argument("--grpc-port", type=int, help="--serve: gRPC port (default 9876; 0: free)")
        q.add_argument("--web-port", type=int, help="--serve: web port (default 9090; 0: free)")
        q.add_argument("--metrics", metavar="PATH", help="write the metrics as JSON here")
        q.add_argument("--logs", metavar="PATH.parquet", help="write every logged channel here")
        q.add_argument("--json", action="store_true", help="print the metrics as JSON on stdout")
        q.add_argument("--quiet", action="store_true", help="no progress line on stderr")
        q.add_argument(
            "--full-frame",
            action="store_true",
            help="PyBullet: render and search the whole image every frame (slower; by default "
            "only the window the scene can reach)",
        )
        q.add_argument(
            "--scene-window",
            action="store_true",
            help="PyBullet: while nothing records the images, render the window the whole scene "
            "can reach (by default only the marker and a band of the scene around it)",
        )
        q.add_argument(
            "--render-worker",
            choices=["none", "process"],
            default="none",
            help="PyBullet: render and detect in the loop (none, default) or in a worker process",
        )

    r = sub.add_parser("run", help="run a scenario")
    r.add_argument("name", nargs="?")
    r.add_argument("--config", help="a scenario TOML file")
    r.add_argument("--plant", choices=["pybullet", "rust"], default="pybullet")
    r.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    r.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", help="override")
    run_args(r)
    r.set_defaults(func=cmd_run)

    d = sub.add_parser("demo", help="the default experiment in PyBullet, recorded for Rerun")
    d.add_argument("--duration", type=float, help=f"simulated seconds (default {DEMO_DURATION_S})")
    run_args(d)
    d.set_defaults(func=cmd_demo)

    pl = sub.add_parser("plot", help="figures of a run (PNG) from its --logs file")
    pl.add_argument("logs", metavar="RUN.parquet")
    pl.add_argument("--out", required=True, metavar="DIR", help="directory for the PNG files")
    pl.set_defaults(func=cmd_plot)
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
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except _Interrupted:
        return EXIT_INTERRUPTED
    except KeyboardInterrupt:
        print("uvs: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (ValueError, OSError, RuntimeError) as exc:
        print(f"uvs: error: {exc}", file=sys.stderr)
        return 2


def entry() -> None:
    """Console entry point: on Ctrl-C exit at once with 130, without a traceback nor waiting
    for the interpreter's teardown."""
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    if code == EXIT_INTERRUPTED:
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    entry()
