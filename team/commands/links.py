"""``links``: what links between robots cost the team (range, loss, relaying; issue 11)."""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path

from common.numbers import to_float
from sim.dataset import open_dataset
from team.commands.options import add_quiet, int_list, positive
from team.experiments.engine import make_engine
from team.experiments.links_study import LinksScale, links_study
from team.links import CommsError

DEFAULT_JOBS = os.cpu_count() or 1


def _numbers(name):
    def parse(text):
        try:
            values = [to_float(v) for v in text.split(",") if v.strip()]
        except ValueError:
            raise CommsError(f"{name} must be comma-separated numbers, got {text!r}") from None
        if not values:
            raise CommsError(f"{name} is empty: give at least one value")
        return tuple(values)
    return parse


def cmd_links(args) -> int:
    start = time.perf_counter()
    scale = LinksScale(teams=tuple(args.teams), ranges=_numbers("--ranges")(args.ranges),
                       losses=_numbers("--losses")(args.losses), relays=tuple(args.relays), walls=not args.no_walls,
                       period=args.period, seeds=args.seeds, datasets=args.datasets,
                       frames=args.frames or LinksScale().frames)
    dataset = open_dataset(args.dataset) if args.dataset else None
    queries = open_dataset(args.queries) if args.queries else None
    if dataset is not None and args.frames is None:
        scale = dataclasses.replace(scale, frames=dataset.frames)
    with make_engine("local", jobs=args.jobs) as engine:
        out = links_study(Path(args.out), scale, progress=not args.quiet, dataset=dataset, queries=queries,
                          engine=engine)
    timings = json.loads((out / "timings.json").read_text())
    print(f"links studied in {time.perf_counter() - start:.0f} s ({', '.join(f'{k} {v:.0f} s' for k, v in timings.items())}): "
          f"{out / 'links_report.md'}, {out / 'links.png'}, {out / 'links_cells.csv'}")
    return 0


def add_commands(sub) -> None:
    d = LinksScale()
    p = sub.add_parser("links", help="share, teammate %%, unseen-area recognition and bytes against link range and "
                                     "loss, by team size, with and without relaying (resumable)")
    p.add_argument("--out", required=True)
    p.add_argument("--teams", type=int_list("--teams", minimum=2), default=list(d.teams),
                   help=f"team sizes (default {','.join(map(str, d.teams))})")
    p.add_argument("--ranges", default=",".join(f"{r:g}" for r in d.ranges),
                   help="link ranges R in metres (default %(default)s; the unlimited link is always run)")
    p.add_argument("--losses", default=",".join(f"{x:g}" for x in d.losses),
                   help="loss probabilities P (default %(default)s; P = 0 is the unlimited link)")
    p.add_argument("--relays", type=int_list("--relays", minimum=0), default=list(d.relays),
                   help=f"relay hop limits H (default {','.join(map(str, d.relays))}; 0: no relaying)")
    p.add_argument("--no-walls", action="store_true", help="leave out the walls=on point")
    p.add_argument("--period", type=positive("--period"), default=d.period, help=f"sharing period (default {d.period})")
    p.add_argument("--seeds", type=positive("--seeds"), default=d.seeds, help=f"learning seeds (default {d.seeds})")
    p.add_argument("--datasets", type=positive("--datasets"), default=d.datasets,
                   help=f"training datasets, each with a query dataset (default {d.datasets})")
    p.add_argument("--frames", type=positive("--frames"), default=None,
                   help=f"frames per training dataset and rounds per run (default {d.frames}, or the --dataset's)")
    p.add_argument("--dataset", default=None, help="study this dataset instead of recording one (with --queries)")
    p.add_argument("--queries", default=None, metavar="QUERY_DATASET",
                   help="the --dataset's held-out query dataset (recorded with another seed)")
    p.add_argument("--jobs", type=positive("--jobs"), default=DEFAULT_JOBS,
                   help=f"worker processes (default {DEFAULT_JOBS}: all cores)")
    add_quiet(p)
    p.set_defaults(func=cmd_links, paths=("out", "dataset", "queries"))
