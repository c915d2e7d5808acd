"""``robot`` (one robot as its own process over zenoh) and ``net`` (a team of them on
loopback, with real faults, gathered into a run directory like ``learn``'s)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from common.console import guard_stdout
from common.errors import InputError
from sim.dataset import open_dataset
from team.commands.options import add_memory_options, add_quiet, id_list, memory_of, memory_text, positive, positive_number, whole
from team.team import TeamConfig
from team.view import SNAPSHOT_EVERY, parse_address


EXPOSED_WARNING = ("the Foxglove view is a plain WebSocket without authentication: anyone who reaches {address} "
                   "sees the robots' cameras, memories and keyframes{tls}; leave the host out (127.0.0.1) unless "
                   "you own the network")
INSECURE_WARNING = ("--insecure: links are plain TCP: anyone who reaches the ports reads every keyframe and can "
                    "disturb the run (messages are still checked with the team key); use TLS (the default of "
                    "'net', --tls-dir for 'robot') on any network you do not own")


def _endpoints(text: str | None, option: str, proto: str = "tcp", listen: bool = False) -> list:
    if not text:
        return []
    out = [e.strip() for e in text.split(",") if e.strip()]
    for e in out:
        kind, sep, rest = e.partition("/")
        host, colon, port = rest.rpartition(":")
        if kind not in ("tcp", "tls") or not sep or not colon or not host or not (port.isascii() and port.isdigit()):
            raise InputError(f"{option} {e!r} is not a zenoh endpoint: write e.g. {proto}/127.0.0.1:7447")
        if not (0 if listen else 1) <= int(port) <= 65535:
            raise InputError(f"{option} {e!r}: port {port} is not a TCP port (1-65535"
                             f"{'; 0 for any free one' if listen else ''})")
        if kind != proto:
            why = "--insecure links are plain TCP" if proto == "tcp" else "with --tls-dir every link is TLS"
            raise InputError(f"{option} {e!r}: {why}: write {proto}/{rest}")
    return out


def _robot_credentials(args):
    """(the team key, the TLS credentials or None) of ``robot``'s options."""
    from team.net import wire
    from team.net.tls import Credentials
    if args.tls_dir and args.insecure:
        raise InputError("give --tls-dir (TLS links) or --insecure (plain TCP), not both")
    if args.tls_dir:
        creds = Credentials.load(args.tls_dir, args.id, args.key_file)
        return creds.team_key, creds
    if not args.insecure:
        raise InputError("give the robot its credentials with --tls-dir DIR (made by 'robot-team certs'), or "
                         "--insecure --key-file FILE for plain TCP")
    if not args.key_file:
        raise InputError("--insecure needs --key-file FILE: the team key (64 hex characters)")
    return wire.read_key_file(args.key_file), None


def cmd_robot(args) -> int:
    from team.net.robot import NetRobot, dataset_frames
    key, creds = _robot_credentials(args)
    proto = "tcp" if creds is None else "tls"
    listen = _endpoints(args.listen, "--listen", proto, listen=True)
    connect = _endpoints(args.connect, "--connect", proto)
    viewer = _endpoints(args.viewer, "--viewer", proto)
    camera = args.camera if args.camera is not None else args.id
    if args.live:
        if args.dataset:
            raise InputError("give --dataset or --live, not both")
        from team.net.robot import live_frames
        rounds = args.rounds if args.rounds is not None else 2500
        frames, fps = live_frames(camera, args.seed, rounds, args.size, args.gl, feature=args.feature)
        dataset = f"live seed {args.seed} at {args.size} ({args.gl})"
    elif args.dataset:
        ds = open_dataset(args.dataset)
        rounds = args.rounds if args.rounds is not None else ds.frames
        frames, fps = dataset_frames(ds, camera, rounds, args.loop, feature=args.feature)
        dataset = ds.identity
    else:
        raise InputError("give the robot its frames: --dataset DIR (a recording) or --live (the running simulation)")
    if creds is None:
        print(f"robot-team robot: {INSECURE_WARNING}", file=sys.stderr, flush=True)

    def say(line):
        print(line, flush=True)

    robot = NetRobot(robot_id=args.id, team=tuple(args.team), frames=frames, period=args.period, seed=args.seed,
                     rounds=rounds, key=key, out=Path(args.out), listen=listen, connect=connect, lockstep=args.lockstep,
                     realtime_fps=(args.fps or fps) if args.realtime else None, checkpoint_every=args.checkpoint_every,
                     frame_skip=args.frame_skip, hold_at=args.hold_at, start_timeout=args.start_timeout, tls=creds,
                     dataset=dataset, loop=args.loop, say=say, memory=memory_text(args), feature=args.feature,
                     viewer=viewer[0] if viewer else None, keyframe_encoding=args.keyframe_encoding)
    if args.wait_go:                # net starts it ahead of its resume: everything is loaded; now the word
        say(f"robot {args.id} waiting")
        if sys.stdin.readline().strip() != "go":
            return 0
    robot.run()
    say(f"robot {args.id} done: {robot.next_round} rounds; sent {robot.sent}; received {robot.receiver.accepted}; "
        f"rejected {sum(robot.receiver.rejected.values())}; memory in {args.out}/{robot.robot.name}_memory.npz")
    return 0


def cmd_certs(args) -> int:
    from team.net.tls import make_credentials
    out = Path(args.out)
    team = tuple(args.team)
    make_credentials(out, team, hosts=args.host or (), days=args.days)
    print(f"credentials of team {','.join(map(str, team))} in {out} (0600 files in a 0700 directory): ca.pem, "
          f"robot<i>.pem and robot<i>.key for each robot, team.key; copy ca.pem, team.key and a robot's own two "
          f"files to each machine, and give every robot --tls-dir (valid {args.days} days)")
    return 0


def cmd_net(args) -> int:
    from team.net.launcher import check_faults, parse_faults
    from team.experiments.runner import check_run_dir
    from team.net import wire
    address = parse_address(args.foxglove) if args.foxglove is not None else None
    ds = open_dataset(args.dataset)
    rounds = args.rounds if args.rounds is not None else ds.frames
    from team.commands.learn import dataset_areas
    config = TeamConfig(team=tuple(args.team), period=args.period, seed=args.seed, rounds=rounds,
                        areas=dataset_areas(ds), **memory_of(args))
    config.validate()
    from team.sources import DatasetSource
    # The team and rounds fit the dataset (one line if not); the feature is cached here, once, for every robot.
    source = DatasetSource(ds, config.team, rounds, loop=args.loop, feature=config.feature)
    kills = parse_faults(args.kill, "--kill", config.team, rounds)
    resumes = parse_faults(args.resume, "--resume", config.team, rounds)
    check_faults(kills, resumes, config.team)
    out = Path(args.out)
    check_run_dir(out, replace=args.force)
    if args.key_file:
        wire.read_key_file(args.key_file)
    if args.insecure:
        print(f"robot-team net: {INSECURE_WARNING}", file=sys.stderr, flush=True)
    server, feed = _live_view(args, address, config, ds, source.fps) if address is not None else (None, None)
    try:
        checkpoint_every = args.checkpoint_every if feed is None else min(args.checkpoint_every, args.foxglove_every)
        result, seconds = _run_net(args, config, ds, rounds, kills, resumes, out, checkpoint_every, feed)
    finally:
        if server is not None:
            server.stop()
    rejected = {name: sum(r["messages_rejected"].values()) for name, r in result["net"]["robots"].items()}
    faults = [e for e in result["net"]["events"] if e["event"] not in ("kill", "resume")]
    print(f"{rounds} rounds over zenoh ({result['net']['mode']}, {result['net']['links']}) in {seconds:.1f} s; "
          f"share %: team {result['team_share_percent']:.1f}; rejected messages {rejected}"
          + (f"; {len(faults)} fault event(s) in result.json's net.events" if faults else ""))
    print(f"results in {out}/result.json")
    return 0


def _run_net(args, config, ds, rounds, kills, resumes, out, checkpoint_every, feed):
    """The robots' run, gathered into ``out``: (result, seconds)."""
    from team.experiments.runner import RunOptions
    from team.net.launcher import Launcher, NetRunError, gather, remove_secrets, remove_work, work_dir
    work = work_dir(out)
    try:
        start = time.perf_counter()
        launcher = Launcher(dataset=ds.path, team=config.team, period=args.period, seed=args.seed, rounds=rounds,
                            loop=args.loop, work=work, key_file=Path(args.key_file) if args.key_file else None,
                            lockstep=args.lockstep, realtime=args.realtime, fps=args.fps,
                            checkpoint_every=checkpoint_every, kills=kills, resumes=resumes,
                            frame_skip=args.frame_skip, timeout=args.timeout, tls=not args.insecure,
                            say=lambda line: print(line, flush=True), log_every=args.log_every,
                            progress=not args.quiet, memory=memory_text(args), feature=config.feature,
                            feed=feed, feed_every=args.foxglove_every, keyframe_encoding=config.keyframe_encoding)
        launcher.run()
        result = gather(config, ds, args.loop, work, out, launcher, RunOptions(figures=not args.no_figures),
                        replace=args.force)
        seconds = time.perf_counter() - start
    except NetRunError:
        remove_secrets(work)     # its message names the failing robot's log, kept in the work directory
        raise
    except BaseException:
        remove_work(work)
        raise
    if not args.keep_work:
        remove_work(work)
    return result, seconds


def _live_view(args, address, config, ds, fps):
    """``--foxglove``: the Foxglove WebSocket server (a port in use: one line, before any robot
    starts) and the feed of its view; with ``--foxglove-wait``, once a viewer has subscribed."""
    import ipaddress

    from sim.mcapio import Channels
    from team.view import LiveServer

    host, port = address
    try:
        local = host == "localhost" or ipaddress.ip_address(host).is_loopback
    except ValueError:
        local = False
    channels = Channels()
    server = LiveServer(channels, host, port)
    try:
        return server, _live_feed(args, server, channels, config, ds, fps, local)
    except BaseException:      # interrupted while it waits for a viewer, say
        server.stop()
        raise


def _live_feed(args, server, channels, config, ds, fps, local: bool):
    """The live view's feed (:class:`team.experiments.view.RunFeed`) on ``channels``, served by ``server``."""
    from sim.export import is_imported
    from team.experiments.view import RunFeed
    from team.view import LAYOUT_FILE, FoxgloveView

    host = server.host
    if not local:
        tls = "" if args.insecure else ", which their TLS links keep private"
        print(f"robot-team net: {EXPOSED_WARNING.format(address=f'{host}:{server.port}', tls=tls)}",
              file=sys.stderr, flush=True)
    view = FoxgloveView(config.members, config.sources, fps, start=time.time_ns(), channels=channels)
    if not is_imported(ds):
        view.campus(ds.manifest)
        view.mount(config.team, float(ds.config.camera.mount_height))
    feed = RunFeed(view, config, live=True)
    print(f"foxglove: serving the live view on {server.url} (in Foxglove: Open connection > Foxglove WebSocket, "
          f"then the layout {LAYOUT_FILE})", flush=True)
    if args.foxglove_wait:
        print("foxglove: waiting for a viewer to subscribe before the robots start", flush=True)
        server.wait_for_viewer()
    return feed


def _common(p):
    p.add_argument("--team", type=id_list("--team"), default=[1, 2, 3, 4, 5], help="robot ids, e.g. 1,2,3 or 1-3,7 (default 1-5)")
    p.add_argument("--period", type=positive("--period"), default=15, help="rounds between keyframe broadcasts (default 15)")
    p.add_argument("--seed", type=whole("--seed", 0), default=0, help="run seed (default 0)")
    p.add_argument("--rounds", type=positive("--rounds"), default=None, help="rounds to run (default: the dataset's frames)")
    p.add_argument("--loop", action="store_true", help="replay the recorded patrol again for runs longer than it")
    add_memory_options(p)
    p.add_argument("--lockstep", action="store_true",
                   help="a round advances when every live robot has published the previous one "
                        "(with no fault: byte-identical memories to 'learn')")
    p.add_argument("--realtime", action="store_true", help="free-running at the dataset's fps (default: as fast as it can)")
    p.add_argument("--fps", type=positive_number("--fps"), default=None,
                   help="with --realtime: rounds per second (default: the dataset's fps)")
    p.add_argument("--checkpoint-every", type=positive("--checkpoint-every"), default=100,
                   help="rounds between checkpoints (default 100)")


def add_commands(sub) -> None:
    p = sub.add_parser("robot", help="run one robot as its own process over zenoh")
    p.add_argument("--id", type=positive("--id"), required=True, help="this robot's id (one of --team)")
    p.add_argument("--dataset", default=None, help="dataset directory (from 'robot-team dataset')")
    p.add_argument("--live", action="store_true",
                   help="see the running simulation instead (the campus of --seed; --rounds default 2500)")
    p.add_argument("--size", default="320x240", help="with --live: render size (default 320x240)")
    p.add_argument("--gl", default="egl", choices=["egl", "osmesa"], help="with --live: the headless GL backend")
    _common(p)
    p.add_argument("--out", required=True, help="directory for this robot's memory, report and checkpoints")
    p.add_argument("--listen", default=None, metavar="ENDPOINT", help="zenoh endpoint to listen on, e.g. tcp/0.0.0.0:7447")
    p.add_argument("--connect", default=None, metavar="ENDPOINT,...", help="teammates' endpoints, e.g. tcp/10.0.0.2:7447")
    p.add_argument("--tls-dir", default=None,
                   help="the team's credentials (from 'robot-team certs'): ca.pem, robot<ID>.pem, robot<ID>.key, "
                        "team.key; every link is TLS with mutual authentication")
    p.add_argument("--insecure", action="store_true",
                   help="plain TCP links instead (prints a warning); the team key (--key-file) still checks messages")
    p.add_argument("--key-file", default=None,
                   help="the team key (64 hex characters, mode 0600): needed with --insecure; overrides "
                        "--tls-dir's team.key")
    p.add_argument("--start-timeout", type=positive_number("--start-timeout"), default=120,
                   help="seconds to wait for every teammate before round 0 (default 120)")
    p.add_argument("--camera", type=positive("--camera"), default=None, help="the dataset robot whose frames it sees (default --id)")
    p.add_argument("--hold-at", type=whole("--hold-at", 0), default=None, help=argparse_suppress())
    p.add_argument("--wait-go", action="store_true", help=argparse_suppress())
    p.add_argument("--viewer", default=None, help=argparse_suppress())   # net --foxglove's listener
    p.set_defaults(func=cmd_robot, paths=("dataset", "out", "key_file", "tls_dir"))

    p = sub.add_parser("net", help="run a team as one zenoh process per robot on loopback (faults, lockstep)")
    p.add_argument("dataset", help="dataset directory (from 'robot-team dataset')")
    _common(p)
    p.add_argument("--out", required=True, help="run directory to write (the format 'learn' writes)")
    p.add_argument("--force", action="store_true", help="replace an earlier run at --out (only a run directory)")
    p.add_argument("--kill", default=None, metavar="ID@ROUND,...", help="SIGKILL that robot's process when it reaches that round")
    p.add_argument("--resume", default=None, metavar="ID@ROUND,...",
                   help="restart a killed robot from its last checkpoint when a teammate reaches that round")
    p.add_argument("--key-file", default=None, help="the team key to use (default: a fresh one for the run)")
    p.add_argument("--insecure", action="store_true",
                   help="plain TCP links (prints a warning); default: TLS with a fresh team CA and one certificate "
                        "per robot, made for the run")
    p.add_argument("--log-every", type=whole("--log-every", 0), default=0, metavar="N",
                   help="also print 'robot <i> round <r>' every N rounds (default 0: the progress line only)")
    p.add_argument("--timeout", type=positive("--timeout"), default=1800, help="seconds before the run is given up (default 1800)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--keep-work", action="store_true", help="keep the robots' work directory (logs, checkpoints)")
    p.add_argument("--foxglove", default=None, metavar="[HOST:]PORT",
                   help="serve a live view over the Foxglove WebSocket protocol while the robots run: cameras, "
                        "poses, memories' nodes (from the robots' checkpoints), the keyframes heard on zenoh and "
                        "share %%; on 127.0.0.1 unless a HOST is given (0.0.0.0: every network, where anyone who "
                        "reaches the port sees what the TLS links keep private: the server has no TLS and no "
                        "authentication); 0: any free port; default: off")
    p.add_argument("--foxglove-every", type=positive("--foxglove-every"), default=SNAPSHOT_EVERY, metavar="N",
                   help=f"with --foxglove: rounds between snapshots of the memories' nodes (default "
                        f"{SNAPSHOT_EVERY}); the robots checkpoint every N rounds when --checkpoint-every is more")
    p.add_argument("--foxglove-wait", action="store_true",
                   help="with --foxglove: wait for a viewer to subscribe before the robots start")
    add_quiet(p)
    p.set_defaults(func=cmd_net, paths=("dataset", "out", "key_file"))

    p = sub.add_parser("certs", help="make a team's TLS credentials for robots on several machines")
    p.add_argument("--team", type=id_list("--team"), required=True, help="robot ids, e.g. 1-5")
    p.add_argument("--out", required=True, help="a new directory for them (created 0700)")
    p.add_argument("--host", action="append", default=None, metavar="NAME_OR_IP",
                   help="a name or address of a robot's machine, for the certificates (repeat; localhost and "
                        "127.0.0.1 are always in)")
    p.add_argument("--days", type=positive("--days"), default=365, help="days the certificates are valid (default 365)")
    p.set_defaults(func=cmd_certs, paths=("out",))


def argparse_suppress():
    import argparse
    return argparse.SUPPRESS


def main(argv=None) -> int:
    """``python -m team.commands.net robot ...``: the robot command alone, without loading the
    other commands (matplotlib, scipy): what ``net`` starts, a second or more sooner per process."""
    import argparse
    import signal
    guard_stdout()
    parser = argparse.ArgumentParser(prog="robot-team")
    sub = parser.add_subparsers(dest="command", required=True)
    add_commands(sub)
    args = parser.parse_args(argv)
    if args.command != "robot":
        parser.error("only the robot command runs this way: use robot-team net")

    def terminate(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, terminate)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except InputError as exc:
        print(f"robot-team robot: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())

