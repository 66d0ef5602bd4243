"""``lco``: the toolkit's command line. Each subcommand is a thin wrapper over library calls."""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path
from typing import Sequence

from .errors import ConfigError, LcoError, ValidationError

__all__ = ["main", "build_parser"]


def _cmd_info(args) -> int:
    from .mcap_io import open_recording
    from .reporting import describe_recording

    with open_recording(args.file) as rec:
        if args.json:
            print(json.dumps(describe_recording(rec, stats=not args.no_stats, as_dict=True),
                             indent=1))
        else:
            print(describe_recording(rec, stats=not args.no_stats))
    return 0


def _cmd_convert(args) -> int:
    from .convert import convert

    inputs = list(args.input)
    output = args.output_opt
    if output is None:
        if len(inputs) < 2:
            raise ValidationError("convert: give the output file (lco convert IN OUT, or "
                                  "lco convert IN [IN ...] -o OUT)")
        output = inputs.pop()
    columns = None
    if args.columns is not None:
        columns = [c.strip() for c in args.columns.split(",")]
        if not all(columns):
            raise ValidationError(f"--columns {args.columns!r}: an empty name; give "
                                  "NAME,NAME,... one per column")
    for line in convert(inputs, output, units=args.units, group=args.group,
                        rate_hz=args.rate_hz, time_column=args.time_column, columns=columns,
                        flight_id=args.flight_id, split_held=not args.keep_held):
        print(line)
    return 0


def _cmd_recover(args) -> int:
    from .mcap_io import recover

    print(recover(args.input, args.output))
    return 0


def _progress(st, t_ns) -> None:
    print(f"  ... t = {t_ns / 1e9:.1f} s of data: {st.packets} datagrams "
          f"({st.bytes_sent / 1e6:.2f} MB) sent, lag {st.max_lag_s * 1e3:.0f} ms at most",
          flush=True)


def _cmd_send(args) -> int:
    import threading

    from ._signals import graceful_stop
    from .monitor import send_all
    from .sources import RecordingSource
    from .udp import UdpSender, parse_udp_url

    host, port = parse_udp_url(args.to)
    src = RecordingSource(args.file)
    if not src.integrity.complete:
        print(f"warning: {args.file}: {src.integrity.reason}; sending what is readable",
              file=sys.stderr)
    stop = threading.Event()
    print(f"sending {args.file} to udp://{host}:{port} at "
          f"{'full speed' if not args.speed else f'{args.speed:g}x real time'}", flush=True)
    with UdpSender(host, port, registry=src.registry,
                   speed=None if args.speed == 0 else args.speed) as tx, \
            graceful_stop(stop.set, "stopping the sender"):
        # every group announced before data: a monitor then knows every channel at once
        tx.announce({g: (info.rate_hz, info.channel_names) for g, info in src.groups.items()})
        send_all(tx, src, stop=stop, progress=_progress)
        st = tx.stats
    print(f"sent {st.blocks} blocks in {st.packets} datagrams ({st.bytes_sent / 1e6:.2f} MB) "
          f"to udp://{host}:{port}, max lag behind schedule {st.max_lag_s * 1e3:.1f} ms"
          + (" (stopped)" if stop.is_set() else ""))
    if st.narrowed_blocks:
        print(f"note: {st.narrowed_blocks} float64 blocks were sent as float32 (the packet "
              "format carries float32)", file=sys.stderr)
    return 0


def _cmd_receive(args) -> int:
    import threading

    from ._signals import graceful_stop
    from .transfer import receive_to_recording

    host, port = _listen_address(args.listen)
    stop = threading.Event()
    with graceful_stop(stop.set, "closing the recording"):
        report = receive_to_recording(host, port, args.output, duration_s=args.duration,
                                      idle_timeout_s=args.idle_timeout,
                                      flight_id=args.flight_id, stop=stop,
                                      announce=lambda addr: print(
                                          f"listening on udp://{addr[0]}:{addr[1]}",
                                          flush=True))
    print(report)
    return 0


def _cmd_demo(args) -> int:
    from .demo import run_demo, run_gvt_demo

    if args.gvt:
        return run_gvt_demo(duration_s=args.duration)
    return run_demo(headless=args.headless, duration_s=args.duration, speed=args.speed,
                    dashboard=args.dashboard)


def _cmd_simulate(args) -> int:
    from simulator import FlightSimulator, load_scenario

    from .mcap_io import write_recording

    sc = load_scenario(args.scenario)
    sim = FlightSimulator(sc, duration_s=args.duration)
    out = Path(args.output)
    write_recording(out, sim, registry=sim.registry, metadata=sim.metadata)
    truth = Path(args.truth) if args.truth else out.with_suffix(".truth.json")
    from ._atomic import atomic_path

    try:
        with atomic_path(truth) as tmp:  # never a partial truth record (a full disk)
            Path(tmp).write_text(sim.truth.to_json(), encoding="utf-8")
    except OSError as exc:
        from .errors import RecordingError

        raise RecordingError(str(truth), None, f"cannot write the truth record: "
                             f"{exc.strerror or exc}") from None
    print(f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB, {sim.flight_duration_s:.0f} s of "
          f"flight) and the truth record {truth} (kept apart: the recording does not carry "
          "its answer)")
    print(f"  static hinge moment crosses zero {len(sim.truth.zero_crossings)} times; "
          f"{len(sim.truth.lco_intervals)} LCO interval(s)")
    return 0


def _cmd_flutter(args) -> int:
    from simulator import load_scenario
    from simulator.analysis import analyse_scenario

    sc = load_scenario(args.scenario)
    res = analyse_scenario(sc, v_max_mps=args.vmax)
    print(res.report())
    if args.plot:
        from .flutter_plot import write_vg_plot

        write_vg_plot(res, args.plot, title=sc.name)
        print(f"V-g / V-f plot: {args.plot}")
    return 0


def _cmd_detect(args) -> int:
    import time
    from collections import Counter

    from .pipeline import Pipeline, load_pipeline_config
    from .sources import RecordingSource

    src = RecordingSource(args.file)
    if not src.integrity.complete:
        print(f"note: {args.file}: {src.integrity.reason}; detecting on what is readable",
              file=sys.stderr)
    cfg = load_pipeline_config(args.config) if args.config else None
    pipe = Pipeline(src.registry, cfg)
    t0 = time.perf_counter()
    events = pipe.run(src)
    wall = time.perf_counter() - t0
    for e in events:
        print(e.to_json() if args.json else str(e))
        if args.details and not args.json:
            print(f"{'':14}{e.details()}")
    counts = Counter(e.kind.value for e in events)
    span = max((g.t_end_ns for g in src.groups.values()), default=0) - \
        min((g.t_start_ns for g in src.groups.values()), default=0)
    print(f"{len(events)} events ({', '.join(f'{k} {v}' for k, v in sorted(counts.items()))}); "
          f"{span / 1e9:.1f} s of data in {wall:.2f} s", file=sys.stderr)
    return 0


def _cmd_model_check(args) -> int:
    from .explain import check_binding, load_model
    from .sources import RecordingSource

    model = load_model(args.model)
    src = RecordingSource(args.recording)
    report = check_binding(model, src, src.registry)
    print(json.dumps(report.to_dict(), indent=1) if args.json else report)
    return 0


def _load_model_or_scenario(ref: str):
    """A model file (docs/model_format.md), or a scenario (file or built-in name) exported
    as one: the two forms ``lco explain --model`` takes."""
    import tomllib
    from pathlib import Path

    from .explain import load_model

    path = Path(ref)
    if path.is_file():
        try:
            doc = tomllib.loads(path.read_text(encoding="utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
            raise ConfigError(f"{path}: not valid TOML ({e})") from None
        if "matrices" in doc or "states" in doc:
            return load_model(path)
    from simulator import load_scenario
    from simulator.export import export_linear_model

    return export_linear_model(load_scenario(ref))


def _scenario_document(ref: str) -> dict | None:
    """The TOML document of ``ref`` when it names a scenario (a file that is not a model
    file, or a built-in name); None for a model file."""
    import tomllib
    from importlib import resources
    from pathlib import Path

    path = Path(ref)
    if path.is_file():
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
        return None if ("matrices" in doc or "states" in doc) else doc
    res = resources.files("simulator.scenarios") / f"{ref}.toml"
    return tomllib.loads(res.read_text(encoding="utf-8")) if res.is_file() else None


def _cmd_explain(args) -> int:
    import tomllib
    from pathlib import Path

    from .explain import ExplainConfig, explain
    from .explain._response import is_deterministic
    from .sources import RecordingSource

    model = _load_model_or_scenario(args.model)
    cfg = ExplainConfig()
    if args.config:
        try:
            cfg = ExplainConfig.from_dict(tomllib.loads(Path(args.config).read_text("utf-8")))
        except (OSError, tomllib.TOMLDecodeError) as e:
            raise ConfigError(f"{args.config}: {e}") from None
    src = RecordingSource(args.recording)

    # a model without process noise takes the response path (candidate fits), another the
    # spectral one (windows)
    what = "candidate fits" if is_deterministic(model) else "spectral windows"

    def progress(done, total):
        print(f"\r{what} {done}/{total}", end="" if done < total else "\n",
              file=sys.stderr, flush=True)

    result = explain(model, src, src.registry, cfg, progress=progress)
    doc = result.to_dict()
    doc["recording"] = str(args.recording)
    if args.output:
        out = Path(args.output)
        out.mkdir(parents=True, exist_ok=True)
        (out / "explain.json").write_text(json.dumps(doc, indent=1, allow_nan=False),
                                          encoding="utf-8")
        from .explain_report import write_report

        write_report(result, out / "explain.html", str(args.recording))
        written = [out / "explain.json", out / "explain.html"]
        if result.response is not None and result.fits:
            # the response path's leading fit, written into the analyst's model
            from .explain import augmented_model, save_model

            rs = result.response
            fit = rs.candidate_with(result.fits[0].mechanism, result.fits[0].parameters)
            written.append(save_model(augmented_model(
                model, fit, rs.joint, rs.friction_smoothing_rate), out / "model_fitted.toml"))
        elif result.response is None and result.naming.top != "none":
            # the flight path's named element written into the analyst's model's joint
            from .explain import flight_fitted_model, save_model

            top = result.naming.hypotheses[0]
            fit = next((f for f in result.fits if f.mechanism == top.mechanism), None)
            params = {**top.parameters, **(fit.parameters if fit else {})}
            fitted, notes = flight_fitted_model(model, top.mechanism, params, result.evidence,
                                                result.evidence.joint)
            for note in notes:
                print(f"note: {note}", file=sys.stderr)
            if fitted is not None:
                written.append(save_model(fitted, out / "model_fitted.toml"))
            sc_doc = _scenario_document(args.model)
            if sc_doc is not None:
                # a scenario as the model: the element added to it, flyable by lco simulate
                import tomli_w

                from simulator.export import fitted_scenario_document

                sdoc, notes = fitted_scenario_document(sc_doc, top.mechanism, params)
                for note in notes:
                    print(f"note: {note}", file=sys.stderr)
                if sdoc is not None:
                    path = out / "scenario_fitted.toml"
                    path.write_text(tomli_w.dumps(sdoc), encoding="utf-8")
                    written.append(path)
        print(", ".join(str(p) for p in written), file=sys.stderr)
    print(json.dumps(doc, indent=1, allow_nan=False) if args.json else result.summary())
    return 0


def _cmd_model_export(args) -> int:
    from simulator import load_scenario
    from simulator.export import export_linear_model

    from .explain import save_model

    model = export_linear_model(load_scenario(args.scenario))
    path = save_model(model, args.output)
    print(f"{path}: {model.n_states} states, inputs {[i.name for i in model.inputs]}, "
          f"outputs {[o.channel for o in model.outputs]}, joint "
          f"{[j.name for j in model.joints]}", file=sys.stderr)
    return 0


def _cmd_rerun(args) -> int:
    import os
    from pathlib import Path

    os.environ.setdefault("RERUN_ANALYTICS", "0")
    try:
        from .rerun_view import write_rrd
    except ImportError as exc:
        raise LcoError(f"the Rerun view needs rerun-sdk: pip install 'lco-toolkit[rerun]' "
                       f"({exc})") from None
    from .pipeline import load_pipeline_config

    out = args.output or str(Path(args.file).with_suffix(".rrd"))
    cfg = load_pipeline_config(args.config) if args.config else None
    s = write_rrd(args.file, out, detect=args.detect, config=cfg)
    print(f"{s.path}: {s.channels} channels, {s.samples} samples, {s.events} events "
          f"(from the {s.events_from}); open it with: rerun {s.path}")
    return 0


def _cmd_stream(args) -> int:
    import threading

    from ._signals import graceful_stop
    from .monitor import stream_scenario
    from .udp import parse_udp_url

    host, port = parse_udp_url(args.to)
    print(f"streaming {args.scenario} to udp://{host}:{port} at "
          f"{'full speed' if not args.speed else f'{args.speed:g}x real time'}", flush=True)
    stop = threading.Event()
    with graceful_stop(stop.set, "stopping the stream"):
        st = stream_scenario(args.scenario, host, port, speed=args.speed or None,
                             duration_s=args.duration, max_gap_wait_s=args.max_gap_wait,
                             stop=stop, progress=_progress)
    print(f"sent {st.blocks} blocks in {st.packets} datagrams ({st.bytes_sent / 1e6:.2f} MB), "
          f"max lag behind schedule {st.max_lag_s * 1e3:.1f} ms"
          + (" (stopped)" if stop.is_set() else ""))
    return 0


def _cmd_monitor(args) -> int:
    import datetime
    import threading

    from ._signals import graceful_stop
    from .monitor import ConsolePulse, Monitor, RerunSink, open_source
    from .pipeline import load_pipeline_config
    from .transfer import LinkRecorder

    cfg = load_pipeline_config(args.config) if args.config else None
    host, _, port = args.dashboard.rpartition(":")
    if not args.headless and not port.isdigit():
        raise LcoError(f"--dashboard {args.dashboard!r}: write HOST:PORT, e.g. 127.0.0.1:8050")
    stop = threading.Event()
    src = open_source(args.source, speed=args.speed, duration_s=args.duration,
                      idle_timeout_s=args.idle_timeout, stop=stop, idle_from_start=True)
    sinks = [ConsolePulse(30.0)] if args.headless else []
    # the dashboard first, Rerun next, the recording last: a start-up error (a port in
    # use) leaves no half-written recording and no Rerun proxy behind
    if not args.headless:
        try:
            from .dashboard import build_app, serve_dashboard
        except ImportError as exc:
            raise LcoError(f"the dashboard needs dash: pip install 'lco-toolkit[dashboard]' "
                           f"({exc}), or run with --headless") from None
        from .live_state import LiveState

        state = LiveState()
        sinks.append(state)
        control = getattr(src, "control", None)
        if control is not None:
            control.hold_at_end = True  # the end of a replay waits for a seek (or Ctrl-C)
        _, url = serve_dashboard(build_app(state, registry_of=lambda: src.registry,
                                           replay=control, limits=_limits(args.limit)),
                                 host=host or "127.0.0.1", port=int(port))
        print(f"dashboard: {url}", flush=True)
    if args.rerun:
        sinks.insert(0, RerunSink(args.rerun, lambda: src.registry))
        if sinks[0].url:
            print(f"rerun view: rerun {sinks[0].url}", flush=True)
    out = args.record or datetime.datetime.now(datetime.timezone.utc).strftime(
        "lco-monitor-%Y%m%dT%H%M%SZ.mcap")
    rx = getattr(src, "receiver", None)
    rec = LinkRecorder(out, registry=None if rx is not None else src.registry,
                       metadata=getattr(src, "metadata", None), receiver=rx)

    def show(e):
        if not args.quiet:
            print(str(e), flush=True)

    print(f"monitoring {args.source}; recording to {out}", flush=True)
    mon = Monitor(src, config=cfg, recorder=rec, sinks=sinks, on_event=show)
    for s in sinks:
        if hasattr(s, "on_operator"):
            s.on_operator = mon.inject  # marks and acknowledgements go to the recording

    def wind_down():  # Ctrl-C or SIGTERM: the source ends, the recording is closed
        stop.set()
        control = getattr(src, "control", None)
        if control is not None:
            control.stop()

    with graceful_stop(wind_down, "closing the recording"):
        report = mon.run(stop)
    print(report)
    return 0


def _cmd_warmup(args) -> int:
    from ._warmup import uncached_kernels, warm_up

    todo = uncached_kernels()
    if not todo and not args.force:
        print("numba kernels: all cached already (lco warmup --force compiles them again)")
        return 0
    print(f"compiling {len(todo) or 'all'} numba kernels once, in {args.processes} "
          f"processes (about 30 s on 2 cores; later runs load them from the cache) ...",
          flush=True)
    print(warm_up(args.processes))
    return 0


def _cmd_scenarios(args) -> int:
    from simulator import builtin_scenarios

    for name, desc in builtin_scenarios().items():
        print(f"{name:<26} {desc}")
    return 0


def _limits(items) -> dict:
    """``--limit CHART=HIGH`` (+-HIGH) or ``CHART=LOW:HIGH`` -> {chart: (low, high)}."""
    out = {}
    for item in items or ():
        chart, sep, value = item.partition("=")
        try:
            lo, _, hi = value.partition(":")
            out[chart.strip()] = (float(lo), float(hi)) if hi else (-abs(float(lo)),
                                                                     abs(float(lo)))
        except ValueError:
            sep = ""
        if not sep:
            raise LcoError(f"--limit {item!r}: write CHART=HIGH (for +-HIGH) or "
                           f"CHART=LOW:HIGH, CHART one of hm, surface, airframe, nz")
    return out


def _listen_address(text: str) -> tuple[str, int]:
    from .udp import parse_udp_url

    return parse_udp_url(text)


class _OneLineHelp(argparse.HelpFormatter):
    """Keeps every subcommand and its help on one line of `lco --help` (argparse measures
    the subcommand column two characters short)."""

    def __init__(self, prog):
        super().__init__(prog, max_help_position=24, width=120)

    def add_argument(self, action):
        super().add_argument(action)
        self._action_max_length += 2


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``lco`` (exposed for documentation and tests)."""
    p = argparse.ArgumentParser(
        prog="lco",
        description="Flight-test LCO monitoring and post-flight analysis toolkit.",
        formatter_class=_OneLineHelp,
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)

    s = sub.add_parser("demo", help="the demonstration: scenario (b) streamed over UDP into "
                       "the live monitor and its dashboard")
    s.add_argument("--headless", action="store_true", help="no dashboard: print the "
                   "detections and the recording's path")
    s.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop after S seconds (wall time; --gvt: of flight time)")
    s.add_argument("--speed", type=float, default=1.0, help="multiple of real time")
    s.add_argument("--dashboard", default="127.0.0.1:8050", metavar="[HOST:]PORT")
    s.add_argument("--gvt", action="store_true", help="instead: replay the real F-16 GVT "
                   "sample over UDP into a recorder and check it bit for bit")
    s.set_defaults(func=_cmd_demo)

    s = sub.add_parser("simulate", help="fly a scenario (built-in name or TOML file) and "
                       "record it to MCAP, with the truth record beside it")
    s.add_argument("scenario", help="built-in name (lco scenarios) or a .toml file")
    s.add_argument("-o", "--output", required=True, help="MCAP file to write")
    s.add_argument("--truth", help="truth record JSON (default: OUTPUT with .truth.json)")
    s.add_argument("--duration", type=float, metavar="S", help="fly only the first S seconds")
    s.set_defaults(func=_cmd_simulate)

    s = sub.add_parser("flutter", help="linear flutter speed and frequency, V-g/V-f plot and "
                       "describing-function LCO prediction of a scenario")
    s.add_argument("scenario")
    s.add_argument("--vmax", type=float, metavar="M/S", help="top of the airspeed sweep")
    s.add_argument("--plot", metavar="FILE.html", help="write the V-g / V-f plot (plotly)")
    s.set_defaults(func=_cmd_flutter)

    s = sub.add_parser("detect", help="run the online detectors over a recording as fast as "
                       "possible and print the events in time order")
    s.add_argument("file", help="MCAP recording")
    s.add_argument("--json", action="store_true", help="one JSON event per line")
    s.add_argument("--details", action="store_true", help="every channel and value of each "
                   "event on a line under it")
    s.add_argument("--config", metavar="DETECT.toml", help="detector configuration "
                   "(docs/detectors.md)")
    s.set_defaults(func=_cmd_detect)

    s = sub.add_parser("model", help="linear model files (docs/model_format.md)")
    msub = s.add_subparsers(dest="model_command", metavar="ACTION", required=True)
    m = msub.add_parser("check", help="bind a model file to a recording: which channel "
                        "drives each input and output, the flight conditions met, and that "
                        "the model is stable there (or one error naming all that is missing)")
    m.add_argument("model", help="model file (TOML)")
    m.add_argument("recording", help="MCAP recording")
    m.add_argument("--json", action="store_true", help="the report as JSON")
    m.set_defaults(func=_cmd_model_check)
    m = msub.add_parser("export", help="write a scenario's linear part (its nonlinear "
                        "elements off) as a model file, with a joint at the hinge")
    m.add_argument("scenario", help="built-in scenario name or scenario TOML")
    m.add_argument("-o", "--output", required=True, metavar="MODEL.toml",
                   help="model file to write")
    m.set_defaults(func=_cmd_model_export)

    s = sub.add_parser("explain", help="where a recording departs from a model, and which "
                       "missing physics explains it (freeplay, friction, a cubic spring, a "
                       "gauge error, a missing mode), with the evidence")
    s.add_argument("recording", help="MCAP recording")
    s.add_argument("--model", required=True, metavar="MODEL",
                   help="model file (docs/model_format.md), or a scenario (file or built-in "
                   "name) whose linear part is the model")
    s.add_argument("-o", "--output", metavar="REPORT_DIR",
                   help="write explain.json and the report explain.html (opens offline) there")
    s.add_argument("--json", action="store_true", help="print the result as JSON")
    s.add_argument("--config", metavar="EXPLAIN.toml", help="[locate] and [name] settings")
    s.set_defaults(func=_cmd_explain)

    s = sub.add_parser("rerun", help="write the Rerun log view of a recording (.rrd): every "
                       "channel, events, modal estimates, the zero band")
    s.add_argument("file", help="MCAP recording")
    s.add_argument("-o", "--output", metavar="FILE.rrd", help="default: FILE with .rrd")
    g = s.add_mutually_exclusive_group()
    g.add_argument("--detect", dest="detect", action="store_true", default=None,
                   help="run the detectors for the events (default: only when the recording "
                   "holds none)")
    g.add_argument("--no-detect", dest="detect", action="store_false",
                   help="use the recording's own events")
    s.add_argument("--config", metavar="DETECT.toml", help="detector configuration")
    s.set_defaults(func=_cmd_rerun)

    s = sub.add_parser("monitor", help="live monitor: detectors on a stream, recording every "
                       "sample and event, optional Rerun view")
    s.add_argument("--source", required=True, metavar="SRC",
                   help="udp://HOST:PORT, sim:SCENARIO or replay:FLIGHT.mcap")
    s.add_argument("--speed", type=float, default=1.0,
                   help="pace of sim: and replay: sources (multiple of real time; 0 = as fast "
                   "as possible)")
    s.add_argument("-o", "--record", metavar="FILE.mcap", help="recording (default: "
                   "lco-monitor-<UTC time>.mcap here)")
    s.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (wall "
                   "time for udp:, flight time for sim:)")
    s.add_argument("--idle-timeout", type=float, metavar="S",
                   help="udp: stop S seconds after the last datagram (or after the start "
                   "when none comes)")
    s.add_argument("--rerun", metavar="MODE", help="save:FILE.rrd, spawn or serve[:PORT] "
                   "(Rerun's gRPC proxy on 127.0.0.1, default port 9876)")
    s.add_argument("--dashboard", default="127.0.0.1:8050", metavar="[HOST:]PORT",
                   help="where the dashboard is served (default 127.0.0.1:8050)")
    s.add_argument("--headless", action="store_true", help="no dashboard")
    s.add_argument("--limit", action="append", metavar="CHART=[LOW:]HIGH",
                   help="a limit line on a strip chart (hm in N·m; surface, airframe, nz in "
                   "g), e.g. --limit hm=15000 --limit nz=-3:8; repeat for each chart")
    s.add_argument("--config", metavar="DETECT.toml", help="detector configuration")
    s.add_argument("--quiet", action="store_true", help="no event lines, only the summary")
    s.set_defaults(func=_cmd_monitor)

    s = sub.add_parser("stream", help="fly a scenario and send it as UDP telemetry, paced in "
                       "real time")
    s.add_argument("scenario", help="built-in scenario or scenario file")
    s.add_argument("--to", required=True, metavar="udp://HOST:PORT")
    s.add_argument("--speed", type=float, default=1.0,
                   help="multiple of real time (0 = as fast as possible)")
    s.add_argument("--duration", type=float, metavar="S", help="flight time to fly")
    s.add_argument("--max-gap-wait", type=float, metavar="S",
                   help="wait at most S s (wall) through a gap in the data, such as the "
                   "recorder being off between ground run and flight (default: all of it)")
    s.set_defaults(func=_cmd_stream)

    s = sub.add_parser("warmup", help="compile and cache the numba kernels now (a first "
                       "run otherwise waits for them)")
    s.add_argument("--processes", type=int, default=2, help="parts compiled at once")
    s.add_argument("--force", action="store_true", help="compile even when cached")
    s.set_defaults(func=_cmd_warmup)

    s = sub.add_parser("scenarios", help="list the built-in scenarios")
    s.set_defaults(func=_cmd_scenarios)

    s = sub.add_parser("info", help="print what a recording holds: groups, channels with "
                       "units, time span, events, integrity")
    s.add_argument("file", help="MCAP recording")
    s.add_argument("--json", action="store_true", help="machine-readable output")
    s.add_argument("--no-stats", action="store_true", help="skip per-channel min/max/NaN "
                   "(faster on big files)")
    s.set_defaults(func=_cmd_info)

    s = sub.add_parser("convert", help="convert CSV/Parquet exports to MCAP and back "
                       "(direction from the file suffixes)")
    s.add_argument("input", nargs="+", help=".csv, .parquet or .mcap, then the output unless "
                   "-o is given; several tables become one recording, a group each")
    s.add_argument("-o", "--output", dest="output_opt", metavar="OUT",
                   help=".mcap, or .csv/.parquet (one file per group: NAME.GROUP.csv when the "
                   "recording has several groups)")
    s.add_argument("--columns", metavar="NAME,NAME,...", help="column names of a table "
                   "without a header row")
    s.add_argument("--keep-held", action="store_true", help="keep columns held between "
                   "updates at the table's rate (default: carried at their own rate)")
    s.add_argument("--units", metavar="MAP.toml", help="mapping file with channel units "
                   "(see docs/csv_import.md)")
    s.add_argument("--group", help="group name (import) or the one group to export")
    s.add_argument("--rate-hz", type=float, help="sample rate of the table: checked against "
                   "its time column, or the time of a table without one (first row at 0 s)")
    s.add_argument("--time-column", help="name of the time column (default: the first, when "
                   "its name or unit says it is a time)")
    s.add_argument("--flight-id", help="flight id stored in the MCAP (default: file stem)")
    s.set_defaults(func=_cmd_convert)

    s = sub.add_parser("recover", help="write a clean MCAP from a truncated or damaged one")
    s.add_argument("input")
    s.add_argument("output")
    s.set_defaults(func=_cmd_recover)

    s = sub.add_parser("send", help="replay a recording as UDP telemetry, paced in real time")
    s.add_argument("file", help="MCAP recording")
    s.add_argument("--to", required=True, metavar="udp://HOST:PORT")
    s.add_argument("--speed", type=float, default=1.0,
                   help="multiple of real time (0 = as fast as possible)")
    s.set_defaults(func=_cmd_send)

    s = sub.add_parser("receive", help="receive UDP telemetry and record it to MCAP, with "
                       "link statistics")
    s.add_argument("listen", metavar="udp://HOST:PORT", help="address to listen on "
                   "(loopback unless told otherwise)")
    s.add_argument("-o", "--output", required=True, help="MCAP file to write")
    s.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    s.add_argument("--idle-timeout", type=float, default=None, metavar="S",
                   help="stop S seconds after the last datagram")
    s.add_argument("--flight-id", default=None)
    s.set_defaults(func=_cmd_receive)
    return p


#: Commands that serve sockets (the dashboard, UDP): a browser that goes away must raise
#: EPIPE in the server thread, never kill the process with SIGPIPE.
_SERVERS = {"monitor", "demo", "stream", "send", "receive"}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``lco`` command."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if hasattr(signal, "SIGPIPE") and args.command not in _SERVERS:
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)  # `lco info x | head` exits quietly
    try:
        return int(args.func(args) or 0)
    except LcoError as exc:
        print(f"lco {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"lco {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
