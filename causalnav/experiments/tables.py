"""``causalnav tables``: the paper's Tables 1 and 2, recomputed from the scenario configs, beside the printed numbers.

The tables themselves are built in :mod:`causalnav.experiments.paper_tables`, which
``causalnav reproduce`` also writes as ``tables.json``; this module is the subcommand.
"""

from __future__ import annotations

import argparse
import dataclasses
import json

from causalnav.experiments.arguments import add_config_argument, configs_of
from causalnav.experiments.config import load_run_config
from causalnav.experiments.paper_tables import build_tables, render_text

#: The policy as printed, then the reading that reproduces the printed numbers.
DEFAULT_CONFIGS = ("paper-reward", "paper-transition", "paper-reward-as-published", "paper-transition-as-published")


def run(args: argparse.Namespace) -> int:
    names = list(dict.fromkeys(configs_of(args)))  # a config given twice is shown once
    configs = [load_run_config(name) for name in names]
    if args.method is not None:
        from causalnav.errors import UserError

        try:
            configs = [dataclasses.replace(c, bounds=dataclasses.replace(c.bounds, method=args.method)) for c in configs]
        except ValueError as exc:
            raise UserError(f"--method {args.method}: {exc}") from None
    tables = build_tables(configs, names=names)
    if args.json:
        print(json.dumps(tables, indent=2))
    else:
        print(render_text(tables))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("tables", help="recompute the paper's Tables 1 and 2 and the value bounds at the start state")
    p.add_argument("--json", action="store_true", help="print one JSON object (keys table1, table2, values)")
    add_config_argument(p, multiple=True, default=DEFAULT_CONFIGS)
    p.add_argument("--method", choices=("closed_form", "lp"), default=None, help="override every config's bounds.method")
    p.set_defaults(func=run)
