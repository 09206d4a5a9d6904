"""``replication train``: one training run of Algorithm 1 from a config file and/or flags."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from ..config import RunConfig, load_config
from ..storage import OutputExistsError, atomic_open, check_writable

#: flag -> (section, field, type)
OVERRIDES = {
    "alpha": ("learning", "alpha", float),
    "gamma": ("learning", "gamma", float),
    "episodes": ("learning", "episodes", int),
    "q0": ("learning", "q0", float),
    "xi0": ("learning", "xi0", float),
    "xi_f": ("learning", "xi_f", float),
    "zeta": ("reward", "zeta", float),
    "eta": ("reward", "eta", float),
    "seed": ("experiment", "seed", int),
    "name": ("experiment", "name", str),
    "run": ("experiment", "run", str),
}


def register(sub) -> None:
    p = sub.add_parser("train", help="train one run of Algorithm 1",
                       description="Train one run of Algorithm 1 (Q-learning trajectory design).")
    p.add_argument("--config", type=Path, help="run config (.toml or .json); flags override it")
    for flag, (_, _, typ) in OVERRIDES.items():
        p.add_argument(f"--{flag.replace('_', '-')}", dest=flag, type=typ, default=None,
                       metavar=typ.__name__.upper())
    p.add_argument("--time-aware", action="store_true", default=None,
                   help="add the slot index to the state (extension, D10)")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--force", action="store_true", help="replace an existing output")
    p.add_argument("--json", action="store_true", help="print a one-line JSON summary")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def resolve_config(args) -> RunConfig:
    cfg = load_config(args.config) if args.config else RunConfig()
    changes: dict[str, dict] = {}
    for flag, (section, fld, _) in OVERRIDES.items():
        value = getattr(args, flag)
        if value is not None:
            changes.setdefault(section, {})[fld] = value
    if args.time_aware:
        changes.setdefault("learning", {})["time_aware"] = True
    return cfg.replace(**changes) if changes else cfg


def output_path(cfg: RunConfig, out: Path) -> Path:
    return out / f"{cfg.experiment.run}.npz"


def run(args) -> int:
    from ..cli import UserError
    from ..train import final_metrics, train

    cfg = resolve_config(args)
    try:
        path = check_writable(output_path(cfg, args.out), args.force)
    except OutputExistsError as exc:
        raise UserError(str(exc)) from None
    if args.out.exists() and not args.out.is_dir():
        raise UserError(f"--out {args.out} exists and is not a folder")
    result = train(cfg, progress=not args.no_progress and sys.stderr.isatty())
    with atomic_open(path) as f:
        np.savez(f, q=result.q, config=np.array(cfg.to_json()),
                 **{c: result.summary[c].to_numpy() for c in result.summary.columns})
    metrics = final_metrics(result.summary)
    report = {**metrics, "steps": result.steps, "wall_s": round(result.wall_s, 3),
              "kernel_s": round(result.kernel_s, 3), "output": str(path)}
    if args.json:
        print(json.dumps(report))
    else:
        print(f"{cfg.experiment.name}/{cfg.experiment.run}: {metrics['episodes']} episodes in "
              f"{result.wall_s:.1f} s; last {metrics['final_window']} episodes: mean return "
              f"{metrics['mean_return']:.1f}, landing rate {metrics['landing_rate']:.3f}, "
              f"average secrecy rate {metrics['avg_secrecy_rate']:.4f} bit/s/Hz -> {path}")
    return 0
