"""The ``swarm`` command.

    swarm run [SCENARIO.toml] [--runner zenoh|inproc] [--mode lockstep|realtime]
              [--seed N] [--set KEY=VALUE ...] [--out DIR]
    swarm sweep SWEEP.toml [--out DIR] [--jobs N] [--runner inproc|zenoh] [--scheduler ADDRESS]
                              run a parameter sweep (see swarm.sweep); resumes where it stopped
    swarm plot DIR [--panel KEY=METRIC,...]   draw a sweep's figures from DIR/aggregate.csv
    swarm scenario            print the built-in default scenario (commented TOML;
                              --uavs N: with a [fleet] of N UAVs)
    swarm bench               print the benchmark figures as one JSON object
    swarm replay RUN_DIR [--step K] [--out PNG]   a step of a run's recording, in words or drawn
    swarm animate RUN_DIR [--out mission.mp4|.gif]  the recording as an animation
    swarm router [--listen ENDPOINT] [--connect ENDPOINT ...] [--zenoh-config FILE]
    swarm deploy certs|acl DIR --uavs ID,...   the lab kit: credentials, router config (deploy/README.md)
    swarm run ... --live [PORT] [--pace X]   the same, watched live in Foxglove (ws://127.0.0.1:8765)
    swarm view SCENARIO --connect ENDPOINT --run-id ID [--port P]   a running swarm's live view
    swarm world SCENARIO (--connect ENDPOINT | --listen ENDPOINT) [--run-id ID] [--out DIR]
    swarm agent --id UAV SCENARIO --connect ENDPOINT [--run-id ID]

Every verb takes -v (debug) or -q (warnings only), before or after it: the
level of our loggers (swarm, agents, netem; not other libraries'), passed on
to the world and agent processes that ``swarm run`` starts. ``swarm --version``
prints the package's version and the git commit when run from a checkout.

Exit status (also at the end of every verb's --help): 0 done, 1 the run (or
a run of the sweep) failed, 2 bad input (scenario, sweep file or arguments,
an output folder that cannot be written, a map too big for this machine's
memory or, over Zenoh, for the wire: all checked before the first step, see
swarm.drivers.preflight), 130 interrupted.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import signal
import sys
from pathlib import Path
from typing import Sequence

from swarm.config import loader as scn
from swarm.config.schema import ScenarioError
from swarm.config.types import Scenario
from swarm.config.vocab import LAYOUTS, RUNNERS, TIME_MODES
from swarm.drivers import console
from swarm.drivers.live import DEFAULT_PACE, LiveSpec
from swarm.outputs.live import DEFAULT_HOST, DEFAULT_PORT
from swarm.sweep.spec import SweepError

log = logging.getLogger("swarm")
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130
EPILOG = (f"exit status: 0 done, {EXIT_FAILED} failed (the run, a run of the sweep, a process of the swarm), "
          f"{EXIT_BAD_INPUT} bad input (scenario, sweep file, arguments, an output folder that cannot be written, "
          f"a map too big: checked before the first step), {EXIT_INTERRUPTED} interrupted (Ctrl-C, SIGTERM)")


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Each option's default at the end of its help, unless the help already says
    it or there is none to say (None, False, an empty list)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "(default" in text or "%(default)" in text or action.default in (None, False, [], argparse.SUPPRESS):
            return text
        return super()._get_help_string(action) or text


class _VersionAction(argparse.Action):
    """``--version``: computed when asked (git is called only then)."""

    def __init__(self, option_strings: list[str], dest: str = argparse.SUPPRESS, help: str | None = None) -> None:
        super().__init__(option_strings, dest=dest, default=argparse.SUPPRESS, nargs=0, help=help)

    def __call__(self, parser: argparse.ArgumentParser, *_: object) -> None:
        from swarm.outputs.provenance import describe

        print(describe())
        parser.exit()


class _Parser(argparse.ArgumentParser):
    """The parser of ``swarm`` and of each verb (argparse makes the verbs' parsers
    of the top one's class): defaults in the help, the exit statuses in the
    epilog, and -v / -q, so they work after the verb too."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        kwargs.setdefault("formatter_class", _HelpFormatter)
        kwargs.setdefault("epilog", EPILOG)
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        level = self.add_mutually_exclusive_group()
        # SUPPRESS: a verb's parser leaves the level given before the verb alone
        level.add_argument("-v", "--verbose", dest="log_level", action="store_const", const=logging.DEBUG,
                           default=argparse.SUPPRESS,
                           help="debug logging, in this process and the processes it starts (default: info)")
        level.add_argument("-q", "--quiet", dest="log_level", action="store_const", const=logging.WARNING,
                           default=argparse.SUPPRESS, help="warnings and errors only, here and in the processes it starts")


def _add_scenario_args(p: argparse.ArgumentParser, required: bool) -> None:
    p.add_argument("scenario", nargs=None if required else "?", help="scenario TOML merged over the default")
    p.add_argument("--seed", type=int, help="override the scenario's seed (default: the scenario's)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one scenario key, e.g. mission.duration_s=60 or 'uavs[0].altitude_m=200'; repeat")


def _add_zenoh_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--connect", help="Zenoh endpoint of the router, e.g. tcp/127.0.0.1:7447")
    p.add_argument("--run-id", default="default", help="the run's id: keys are scoped by it")
    p.add_argument("--mode", choices=TIME_MODES, default="lockstep", help="the time mode (DESIGN.md section 2)")
    p.add_argument("--zenoh-config", help="a Zenoh json5 config file (see deploy/)")
    p.add_argument("--watch-launcher", action="store_true", help=argparse.SUPPRESS)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="swarm", description="UAV swarm search-and-track runtime")
    p.add_argument("--version", action=_VersionAction, help="print the version (and the git commit) and exit")
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a mission and write a run folder")
    _add_scenario_args(run, required=False)
    run.add_argument("--runner", choices=RUNNERS, default="zenoh",
                     help="zenoh: a process per UAV and the world over Zenoh; inproc: all in this process")
    run.add_argument("--mode", choices=TIME_MODES, default="lockstep",
                     help="lockstep: reproducible to the bit; realtime: the wall clock, nobody waits (zenoh runner)")
    run.add_argument("--zenoh-config", help="a Zenoh json5 config file for every process of the run (see deploy/)")
    run.add_argument("--secure", action="store_true",
                     help="zenoh runner: mutual TLS and an access-control list, with fresh credentials in <run>/secrets")
    run.add_argument("--agents-per-process", type=_positive_int, default=1, metavar="K",
                     help="zenoh runner: host K agents in each process (1: each UAV its own process, as on a real UAV)")
    run.add_argument("--out", help="run folder (default: runs/<time>-<name>-s<seed>)")
    _add_record_arg(run)
    run.add_argument("--live", nargs="?", type=_port, const=DEFAULT_PORT, metavar="PORT",
                     help=f"serve a live view on Foxglove's WebSocket protocol while the swarm runs "
                          f"(PORT default: {DEFAULT_PORT}; in Foxglove: Open connection, ws://HOST:PORT)")
    run.add_argument("--live-host", default=DEFAULT_HOST, help="the address the live view listens on")
    run.add_argument("--pace", type=_pace, metavar="X",
                     help=f"lockstep: at most X times real time (0: as fast as it goes; default: "
                          f"{DEFAULT_PACE:g} with --live, 0 without)")
    sweep = sub.add_parser("sweep", help="run a parameter sweep and write its tables and plots")
    sweep.add_argument("sweep", help="the sweep file (TOML)")
    sweep.add_argument("--out", help="the sweep's folder (default: sweeps/<name>)")
    sweep.add_argument("--jobs", type=int, help="parallel runs (default: all cores in process, 1 over Zenoh)")
    sweep.add_argument("--runner", choices=RUNNERS, default="inproc", help="the runner of every run of the sweep")
    sweep.add_argument("--scheduler", metavar="ADDRESS", help="run on this Dask scheduler, e.g. tcp://host:8786")
    sweep.add_argument("--execute", metavar="MODULE:FUNCTION",
                       help="run FUNCTION(scenario, run_dir) -> summary instead of the runner's mission")
    plot = sub.add_parser("plot", help="draw a sweep's figures from its aggregate.csv")
    plot.add_argument("dir", help="the sweep's folder")
    plot.add_argument("--panel", metavar="KEY=METRIC,METRIC,...",
                      help="also one figure of these measures against the swept KEY (plots/panel__vs__KEY.png)")
    scenario = sub.add_parser("scenario", help="print the built-in default scenario")
    scenario.add_argument("--uavs", type=int, help="with a [fleet] of this many UAVs instead of its two")
    scenario.add_argument("--layout", default="line", choices=LAYOUTS, help="the fleet's start layout (default: line)")
    bench = sub.add_parser("bench", help="print benchmark figures as JSON")
    bench.add_argument("--quick", action="store_true", help="fewer repeats (for a smoke check)")
    router = sub.add_parser("router", help="run a Zenoh router for swarms on several hosts")
    router.add_argument("--listen", help="endpoint to listen on; wins over the config file's "
                        "(default without a file: tcp/127.0.0.1:7447)")
    router.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                        help="another router to link to (a router per host); repeat; wins over the file's")
    router.add_argument("--zenoh-config", help="a Zenoh json5 config file")
    _add_deploy_args(sub.add_parser("deploy", help="the lab kit: credentials and router configs (deploy/README.md)"))
    world = sub.add_parser("world", help="run the world process of a swarm")
    _add_scenario_args(world, required=True)
    _add_zenoh_args(world)
    world.add_argument("--out", help="run folder (default: runs/<time>-<name>-s<seed>)")
    world.add_argument("--listen", help="be the run's router, listening here (instead of --connect)")
    world.add_argument("--t0", type=float, default=0.0, help=argparse.SUPPRESS)
    world.add_argument("--launcher-pid", type=int, help=argparse.SUPPRESS)  # with --watch-launcher
    _add_record_arg(world)
    agent = sub.add_parser("agent", help="run one UAV agent process")
    _add_scenario_args(agent, required=True)
    _add_zenoh_args(agent)
    agent.add_argument("--id", required=True, action="append",
                       help="the UAV's id in the scenario; given again, each more UAV hosted in this process")
    view = sub.add_parser("view", help="serve a running swarm's live view (Foxglove WebSocket)")
    _add_scenario_args(view, required=True)
    _add_zenoh_args(view)
    view.add_argument("--host", default=DEFAULT_HOST, help="the address to listen on")
    view.add_argument("--port", type=_port, default=DEFAULT_PORT, help="the WebSocket port")
    world.add_argument("--pace", type=_pace, help=argparse.SUPPRESS)
    _add_recording_verbs(sub)
    return p


def _port(text: str) -> int:
    n = int(text)
    if not 0 <= n <= 65535:
        raise argparse.ArgumentTypeError(f"expected a port 0-65535, got {text}")
    return n


def _pace(text: str) -> float:
    x = float(text)
    if not x >= 0 or x == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite pace >= 0 (times real time), got {text}")
    return x


def _add_record_arg(p: argparse.ArgumentParser) -> None:
    from swarm.outputs.recording import DEFAULT_RECORD, RECORD_LEVELS

    p.add_argument("--record", choices=RECORD_LEVELS, default=DEFAULT_RECORD,
                   help=f"the run's recording, mission.mcap: light without the maps (default: {DEFAULT_RECORD})")


def _add_recording_verbs(sub: argparse._SubParsersAction) -> None:
    replay = sub.add_parser("replay", help="print or draw a step of a run's recording (mission.mcap)")
    replay.add_argument("run_dir", help="the run folder (or its mission.mcap)")
    replay.add_argument("--step", type=int, default=-1, help="the step, negative from the end: -1 the last (default: -1)")
    replay.add_argument("--out", help="draw the step to this PNG instead of printing it")
    animate = sub.add_parser("animate", help="animate a run's recording: the scene and the maps")
    animate.add_argument("run_dir", help="the run folder (or its mission.mcap)")
    animate.add_argument("--out", help="mission.mp4 or a .gif (default: <run folder>/mission.mp4)")
    animate.add_argument("--every", type=_positive_int, help="a frame every this many steps (default: metrics.every_steps)")
    animate.add_argument("--fps", type=_positive_int, default=10, help="frames per second (default: 10)")


def _add_deploy_args(deploy: argparse.ArgumentParser) -> None:
    kit = deploy.add_subparsers(dest="kit", required=True)
    certs = kit.add_parser("certs", help="a CA, a certificate per process, a client config per process")
    acl = kit.add_parser("acl", help="a router's config: mutual TLS and the access-control list")
    for p in (certs, acl):
        p.add_argument("dir", help="the kit's folder (created; keys mode 0600)")
        who = p.add_mutually_exclusive_group(required=True)
        who.add_argument("--uavs", help="the UAV ids, comma-separated")
        who.add_argument("--scenario", help="a scenario file: its UAVs")
        p.add_argument("--routers", default="router", help="the routers' names, comma-separated (default: router)")
    certs.add_argument("--router", default="tls/127.0.0.1:7447", help="the endpoint the clients connect to")
    certs.add_argument("--host", action="append", default=[],
                       help="a name or address the routers are reached at (their certificates say so); repeat")
    acl.add_argument("--name", default="router", help="which router's config to write (default: router)")
    acl.add_argument("--listen", action="append", help="endpoint to listen on (default tls/0.0.0.0:7447); repeat")
    acl.add_argument("--link", action="append", default=[], help="another router's endpoint to link to; repeat")


def _positive_int(text: str) -> int:
    n = int(text)
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text}")
    return n


def _load(args: argparse.Namespace) -> Scenario:
    overrides = list(args.overrides)
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    return scn.load(args.scenario, overrides)


def cmd_run(args: argparse.Namespace) -> int:
    from swarm.drivers.mission import refusal, run_mission
    from swarm.outputs.run_folder import default_run_dir, result_paragraph

    sc = _load(args)
    out = Path(args.out) if args.out else default_run_dir(sc)
    how = (args.runner, args.mode, args.zenoh_config, args.agents_per_process, args.secure)
    paced = args.live is not None and args.mode == "lockstep"  # a live view of a lockstep run: at real time
    pace = args.pace if args.pace is not None else (DEFAULT_PACE if paced else 0.0)
    live = LiveSpec(args.live, args.live_host) if args.live is not None else None
    refused = refusal(sc, out, *how, live=live, pace=pace)
    if refused is not None:
        print(f"swarm: {refused}", file=sys.stderr)
        return EXIT_BAD_INPUT
    summary = run_mission(sc, out, *how, record=args.record, live=live, pace=pace)
    if summary is None:
        return EXIT_FAILED
    print(result_paragraph(summary))
    print(f"Run folder: {out}")
    return EXIT_INTERRUPTED if summary.get("interrupted") else 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from swarm.sweep import Options, run_sweep

    opts = Options(args.out, args.jobs, args.runner, args.scheduler, args.execute)
    try:
        outcome = run_sweep(args.sweep, opts)
    except KeyboardInterrupt:
        log.warning("interrupted: the finished runs are saved; run the same command again to resume")
        return EXIT_INTERRUPTED
    except ConnectionError as e:
        print(f"swarm: {e}", file=sys.stderr)
        return EXIT_FAILED
    out = outcome.out
    print(f"Sweep {outcome.name}: {outcome.total} runs ({outcome.ran} run now), {outcome.ok} ok, "
          f"{outcome.failed} failed.")
    print(f"Results: {out / 'results.csv'}, {out / 'aggregate.csv'}; {outcome.plots} plots in {out / 'plots'}")
    if outcome.failed:
        print(f"{outcome.failed} of {outcome.total} runs failed: their errors are in {out / 'runs'}/<key>.json")
    return EXIT_FAILED if outcome.failed else 0


def cmd_plot(args: argparse.Namespace) -> int:
    from swarm.sweep.plot import draw_panel, draw_plots

    try:
        paths = draw_plots(Path(args.dir))
        if args.panel:
            key, sep, metrics = args.panel.partition("=")
            if not sep:
                raise ValueError(f"--panel takes KEY=METRIC,METRIC,..., got {args.panel!r}")
            paths.append(draw_panel(Path(args.dir), key, [m for m in metrics.split(",") if m]))
    except (OSError, ValueError) as e:
        print(f"swarm: cannot plot {args.dir}: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"{len(paths)} plots in {Path(args.dir) / 'plots'}")
    return 0


def cmd_scenario(args: argparse.Namespace) -> int:
    if args.uavs is None:
        sys.stdout.write(scn.default_text())
        return 0
    try:
        sys.stdout.write(scn.fleet_text(args.uavs, args.layout))
    except ScenarioError as e:
        print(f"swarm: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from swarm.bench.main import run_bench

    before = signal.signal(signal.SIGTERM, signal.default_int_handler)  # SIGTERM as Ctrl-C: the same clean stop
    try:
        figures = run_bench(quick=args.quick)
    except KeyboardInterrupt:
        log.warning("interrupted: no figures (a bench's figures are measured in one run)")
        return EXIT_INTERRUPTED
    finally:
        signal.signal(signal.SIGTERM, before)
    print(json.dumps(figures, indent=2))
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    from swarm.outputs.replay import RecordingError, read_recording, step_text

    try:
        rep = read_recording(Path(args.run_dir), with_maps=args.out is not None)
        if args.out is None:
            print(step_text(rep, args.step))
            return 0
        from swarm.outputs.animate import draw_step

        draw_step(rep, args.step, Path(args.out))
    except RecordingError as e:
        print(f"swarm: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"Step {rep.state(args.step)['step']} drawn: {args.out}")
    return 0


def cmd_animate(args: argparse.Namespace) -> int:
    from swarm.outputs.animate import animate
    from swarm.outputs.replay import RecordingError, read_recording, recording_path

    out = Path(args.out) if args.out else recording_path(Path(args.run_dir)).with_name("mission.mp4")
    try:
        frames = animate(read_recording(Path(args.run_dir)), out, args.every, args.fps)
    except (RecordingError, ValueError) as e:
        print(f"swarm: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"{frames} frames: {out}")
    return 0


def cmd_child(args: argparse.Namespace) -> int:
    from swarm.drivers.runtime.child import serve_child

    return asyncio.run(serve_child(args.command, args, _load(args)))


def cmd_deploy(args: argparse.Namespace) -> int:
    from swarm.deploy.kit import DEFAULT_LISTEN, write_certs, write_router_config

    uavs = [u.id for u in scn.load(args.scenario).uavs] if args.scenario else [u for u in args.uavs.split(",") if u]
    routers = [r for r in args.routers.split(",") if r]
    folder = Path(args.dir)
    try:
        if args.kit == "certs":
            written = write_certs(folder, uavs, routers, args.host, args.router)
        elif args.name not in routers:
            raise ValueError(f"--name {args.name} is not one of --routers {','.join(routers)}")
        else:
            written = [write_router_config(folder, args.name, uavs, args.listen or [DEFAULT_LISTEN], args.link, routers)]
    except (ValueError, OSError) as e:
        print(f"swarm: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print("\n".join(str(p) for p in written))
    return 0


def cmd_router(args: argparse.Namespace) -> int:
    from swarm.drivers.runtime.child import serve_router

    return asyncio.run(serve_router(args.listen, args.zenoh_config, args.connect))


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    console.configure(getattr(args, "log_level", None))
    handlers = {"run": cmd_run, "sweep": cmd_sweep, "plot": cmd_plot, "scenario": cmd_scenario,
                "bench": cmd_bench, "router": cmd_router, "deploy": cmd_deploy, "world": cmd_child, "agent": cmd_child,
                "view": cmd_child,
                "replay": cmd_replay, "animate": cmd_animate}
    try:
        return handlers[args.command](args)
    except (ScenarioError, SweepError) as e:
        print(f"swarm: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    raise SystemExit(main())
