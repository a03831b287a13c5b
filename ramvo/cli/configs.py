"""``ramvo configs``: list the presets, or print one config in full.

    ramvo configs                      one line per preset
    ramvo configs --json               every preset as JSON
    ramvo configs ppo-256 --set epochs=10 [--json]
"""

from __future__ import annotations

import argparse
import json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("name", nargs="?", help="print this config in full (default: list all)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a field of NAME (repeatable), e.g. --set hidden=256")
    parser.add_argument("--json", action="store_true", help="print JSON")


def run(args: argparse.Namespace) -> int:
    from ramvo.configs import PRESETS, SECTIONS, get_config
    from ramvo.errors import ConfigError

    if args.name is None:
        if args.overrides:
            raise ConfigError("--set needs a config NAME, "
                              "e.g. ramvo configs ppo-256 --set hidden=128")
        if args.json:
            print(json.dumps({name: cfg.to_dict() for name, cfg in PRESETS.items()}, indent=2))
            return 0
        width = max(len(name) for name in PRESETS)
        for name, cfg in PRESETS.items():
            scheme = f"{cfg.policy}/{cfg.rl}"
            print(f"{name:<{width}}  T={cfg.glimpses:<2}  H={cfg.hidden:<4}  {scheme:<17}  "
                  f"{cfg.describe()}")
        return 0

    cfg = get_config(args.name, args.overrides)
    data = cfg.to_dict()
    if args.json:
        print(json.dumps(data, indent=2))
        return 0
    changed = f" with {' '.join(args.overrides)}" if args.overrides else ""
    print(f"# {cfg.name}{changed}: {cfg.describe()} (hash {cfg.config_hash()})")
    width = max(len(key) for key in data)
    for section, keys in SECTIONS.items():
        print(f"[{section}]")
        for key in keys:
            print(f"{key:<{width}} = {data[key]}")
    return 0
