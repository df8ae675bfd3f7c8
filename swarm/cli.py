"""The ``swarm`` command.

    swarm run [SCENARIO.toml] [--runner inproc] [--seed N] [--set KEY=VALUE ...] [--out DIR]
    swarm scenario            print the built-in default scenario (commented TOML)
    swarm bench               print the benchmark figures as one JSON object

Exit status: 0 done, 1 the run failed, 2 bad input (scenario or arguments),
130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path
from typing import Sequence

from swarm import scenario as scn

log = logging.getLogger("swarm")
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="swarm", description="UAV swarm search-and-track runtime")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a mission and write a run folder")
    run.add_argument("scenario", nargs="?", help="scenario TOML merged over the default")
    run.add_argument("--runner", choices=["inproc"], default="inproc")
    run.add_argument("--seed", type=int, help="override the scenario's seed")
    run.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    run.add_argument("--out", help="run folder (default: runs/<time>-<name>-s<seed>)")
    sub.add_parser("scenario", help="print the built-in default scenario")
    bench = sub.add_parser("bench", help="print benchmark figures as JSON")
    bench.add_argument("--quick", action="store_true", help="fewer repeats (for a smoke check)")
    return p


def _load(args: argparse.Namespace) -> scn.Scenario:
    overrides = list(args.overrides)
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    return scn.load(args.scenario, overrides)


def cmd_run(args: argparse.Namespace) -> int:
    from swarm.lockstep import run_inproc
    from swarm.outputs import default_run_dir, result_paragraph, write_run
    from swarm.snapshot import final_maps_and_footprints

    sc = _load(args)
    out = Path(args.out) if args.out else default_run_dir(sc)
    result = run_inproc(sc)
    summary = result.recorder.summary(result.wall_time_s, result.interrupted)
    maps, footprints = final_maps_and_footprints(result)
    write_run(out, sc, summary, result.recorder.rows, maps, footprints)
    print(result_paragraph(summary))
    print(f"Run folder: {out}")
    return EXIT_INTERRUPTED if result.interrupted else 0


def cmd_scenario(_: argparse.Namespace) -> int:
    sys.stdout.write(scn.default_text())
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from swarm.bench import run_bench

    print(json.dumps(run_bench(quick=args.quick), indent=2))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    handlers = {"run": cmd_run, "scenario": cmd_scenario, "bench": cmd_bench}
    try:
        return handlers[args.command](args)
    except scn.ScenarioError as e:
        print(f"swarm: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    raise SystemExit(main())
