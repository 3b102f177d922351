"""`cil record`, `cil replay` and `cil bag info`: argument parsing only, the work is in this package."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from cil.runtime.bag.mcapio import BagError
from cil.runtime.connect import add_connection_args

#: how long `cil record --until-finished` waits for its own subscriber to write the state that ended
#: the run (another subscriber saw it first) before it closes the file
_LAST_STATE_WAIT_S = 5.0


def register_record(sub: Any) -> None:
    """`cil record` (entry point ``record`` of group ``cil.commands``)."""
    p = sub.add_parser("record", help="record a running system's bus traffic to an MCAP file",
                       description="Join a running system and record every key of its namespace (or --keys) "
                       "to an MCAP file until Ctrl-C, or until the run ends (--until-finished).")
    p.add_argument("--keys", nargs="+", default=[], metavar="KEY",
                   help="keys relative to the namespace, wildcards allowed (default: every key, '**')")
    p.add_argument("--out", type=Path, required=True, metavar="FILE.mcap", help="the recording to write")
    p.add_argument("--until-finished", action="store_true",
                   help="stop when the run being recorded finishes (its launcher says so on <ns>/run/state)")
    p.add_argument("--compression", choices=("zstd", "lz4", "none"), default="zstd")
    add_connection_args(p)
    p.set_defaults(run=_guard(run_record), exit_at_once=True)  # runtime.console.exit_at_once


def register_replay(sub: Any) -> None:
    """`cil replay` (entry point ``replay`` of group ``cil.commands``)."""
    p = sub.add_parser("replay", help="replay a recording into a running system or one it launches",
                       description="Republish a recording's messages with their original relative timing "
                       "(--speed scales it) or as fast as the subscribers take them (--fast, nothing dropped), "
                       "into a running system (--connect) or into the system of CONFIG, started first "
                       "(--launch; the replay ends when that run ends, with its run folder and results).",
                       epilog="example (docs/recording.md): cil replay A/bus.mcap --connect tcp/127.0.0.1:7447 --speed 1")
    p.add_argument("file", type=Path, help="an MCAP file written by cil record or cil launch --record")
    p.add_argument("--launch", metavar="CONFIG", help="start this config's system and replay into it")
    p.add_argument("--out", type=Path, help="with --launch: the run folder (default: a new folder under runs/)")
    p.add_argument("--keys", nargs="+", default=[], metavar="KEY",
                   help="recorded keys to replay, relative to the namespace, wildcards allowed (default: all but "
                   "the recorded run's own run/state)")
    timing = p.add_mutually_exclusive_group()
    timing.add_argument("--speed", type=float, default=1.0, help="time scale of the original timing "
                        "(2: twice as fast; default: %(default)s)")
    timing.add_argument("--fast", action="store_true",
                        help="back to back, congestion control BLOCK on every key: as fast as subscribers take them")
    add_connection_args(p, need_connect=False)
    p.set_defaults(run=_guard(run_replay), namespace=None)


def register_bag(sub: Any) -> None:
    """`cil bag info` (entry point ``bag`` of group ``cil.commands``)."""
    bag = sub.add_parser("bag", help="inspect MCAP recordings", description="Inspect MCAP recordings.")
    bag_sub = bag.add_subparsers(dest="bag_command", required=True, metavar="COMMAND")
    p = bag_sub.add_parser("info", help="duration, start, end and per key: type, count, rate, bytes")
    p.add_argument("file", type=Path, help="an MCAP file written by cil record or cil launch --record")
    p.set_defaults(run=_guard(run_info))


def _guard(command):
    """Bad files and arguments end in one clear line on stderr, never a traceback."""

    def run(args: argparse.Namespace) -> int:
        try:
            return command(args)
        except BagError as exc:
            print(f"cil {args.command}: {exc}", file=sys.stderr)
            return 2

    return run


def run_record(args: argparse.Namespace) -> int:
    from cil.runtime.bag.recorder import Recorder
    from cil.runtime.config import RecordSettings
    from cil.runtime.connect import open_tool_session
    from cil.runtime.run_state import watch_run_end
    from cil.runtime.schemas import RunState, RuntimeKeys

    settings = RecordSettings(enabled=True, keys=args.keys, compression=args.compression)
    session = open_tool_session(args)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    recorder = Recorder(session, args.namespace, args.out, settings, {"connect": ",".join(args.connect)})
    watch, ended = None, []

    def end(state: RunState) -> None:
        ended.append(state)
        stop.set()

    try:
        recorder.start()
        if args.until_finished:  # after the recorder: the run's last messages come before its end
            watch = watch_run_end(session, args.namespace, end)
        until = "until the run finishes" if args.until_finished else "Ctrl-C to stop"
        print(f"recording {', '.join(recorder.patterns)} to {args.out} ({until})", flush=True)
        stop.wait()
        state_key = RuntimeKeys.RUN_STATE.key(args.namespace)
        if ended and recorder.covers(state_key):  # the state that ended the run is recorded too
            recorder.wait_written(state_key, lambda payload: RunState.model_validate_json(payload) == ended[0],
                                  _LAST_STATE_WAIT_S)
    finally:
        if watch is not None:
            watch.undeclare()
        stats = recorder.stop()
        session.close()
    print(stats.line(), flush=True)
    return 0


def run_replay(args: argparse.Namespace) -> int:
    import asyncio

    from cil.runtime.bag.replay import ReplayPlan, feed_launched, replay_session
    from cil.runtime.config import ConfigError
    from cil.runtime.connect import open_tool_session
    from cil.runtime.console import say

    if bool(args.connect) == bool(args.launch):
        raise ConfigError("replay needs one of --connect ENDPOINT (a running system) or --launch CONFIG")
    if args.speed <= 0:
        raise ConfigError(f"--speed must be > 0, got {args.speed}")
    speed = None if args.fast else args.speed
    plan = ReplayPlan.of(args.file, args.keys)  # a bad file or key is refused before anything starts
    if args.connect:
        stats = asyncio.run(replay_session(lambda: open_tool_session(args), plan, namespace=args.namespace,
                                           speed=speed, out=say))
        say(stats.line())
        return 0

    from cil.runtime.cli import _default_run_dir
    from cil.runtime.config import load_config
    from cil.runtime.config_files import resolve_config
    from cil.runtime.launcher import launch

    config_path = resolve_config(args.launch)
    cfg = load_config(config_path)
    if args.namespace:
        cfg = cfg.model_copy(update={"namespace": args.namespace})
    run_dir = (args.out or _default_run_dir(config_path)).resolve()
    result = asyncio.run(launch(cfg, run_dir, out=say,
                                beside=lambda launcher: feed_launched(launcher, plan, speed=speed, out=say)))
    return result.exit_code


def run_info(args: argparse.Namespace) -> int:
    from cil.runtime.bag.info import bag_info, render

    print(render(bag_info(args.file)))
    return 0
