"""`cil experiment`: the paper's offline k-fold evaluation of the concept memory."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any


def register(sub: Any) -> None:
    p = sub.add_parser("experiment", help="the paper's offline k-fold experiment on the concept memory",
                       description="Learn the demonstrations fold by fold (scoring each before learning it), "
                       "classify the held-out fold, and write results.json, report.md and Figs. 4-5.")
    p.add_argument("--folds", type=int, default=5, help="k of k-fold cross validation (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the split, the order and the memory")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--dataset", type=Path, help="a file written by cil record-demos (default: record one now)")
    p.add_argument("--per-action", type=int, default=15, help="when recording: demonstrations per action")
    p.add_argument("--params", type=Path, help="JSON or TOML file of MemoryParams fields to override")
    p.add_argument("--workers", type=int, default=2, help="folds learned in parallel processes")
    p.set_defaults(run=run)


def _load_params(path: Path | None):
    import tomllib

    from pydantic import ValidationError

    from agents.memory.params import MemoryParams
    from runtime.config import ConfigError

    if path is None:
        return MemoryParams()
    text = path.read_text(encoding="utf-8")
    try:
        data = json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
        return MemoryParams.model_validate(data)
    except (ValueError, ValidationError) as exc:
        raise ConfigError(f"{path}: invalid memory params: {exc}") from exc


def run(args: argparse.Namespace) -> int:
    from experiment.run import run_experiment
    from behaviours.dataset import DemoDataset
    from sim.recording import record_dataset

    started = time.perf_counter()
    params = _load_params(args.params)
    if args.dataset:
        dataset = DemoDataset.load(args.dataset)
        print(f"dataset {args.dataset}: {len(dataset)} demonstrations")
    else:
        print(f"recording {args.per_action} demonstrations per action (seed {args.seed}) ...", flush=True)
        dataset = record_dataset(per_action=args.per_action, seed=args.seed)
        dataset.save(args.out / "dataset.npz")
        print(f"recorded {len(dataset)} demonstrations in {time.perf_counter() - started:.1f} s", flush=True)
    results = run_experiment(dataset, args.folds, args.seed, out_dir=args.out, params=params,
                             progress=lambda line: print(line, flush=True), workers=args.workers)
    print(f"accuracy {100 * results['accuracy_mean']:.1f} +- {100 * results['accuracy_std']:.1f} %, "
          f"WM {results['wm_mean']:.1f} +- {results['wm_std']:.2f}, LTM {results['ltm_mean']:.1f} +- "
          f"{results['ltm_std']:.2f}; total {time.perf_counter() - started:.1f} s -> {args.out}/results.json")
    return 0
