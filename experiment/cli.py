"""`cil experiment`: the paper's offline k-fold evaluation of the concept memory, its baselines and conditions."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from cil.datasets.cli import add_reader_args
from cil.datasets.formats import FORMATS


def register(sub: Any) -> None:
    p = sub.add_parser("experiment", help="the paper's offline k-fold experiment on the concept memory",
                       description="Learn the demonstrations fold by fold (scoring each before learning it), "
                       "classify the held-out fold, run the baselines on the same folds, and write results.json, "
                       "report.md and Figs. 4-5. With --conditions: the grid of conditions (conditions.json, "
                       "fig_conditions.png).")
    p.add_argument("--folds", type=int, default=5, help="k of k-fold cross validation (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the recording, the split, the order and the memory")
    p.add_argument("--seeds", type=int, nargs="+", metavar="SEED",
                   help="several seeds, their folds pooled (the reported figures: --seeds 0 1 2 3 4)")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--dataset", help=f"the demonstrations: {FORMATS}; with several seeds a pattern such as "
                   "out/dataset-seed{seed}.npz (default: record one per seed)")
    p.add_argument("--test", metavar="FILE", help="an archive's own held-out set (e.g. --dataset X_TRAIN.ts --test "
                   "X_TEST.ts), read as --dataset is, but not a bag: no folds, every --dataset demonstration is "
                   "learned in an order shuffled by --seed, then these are classified (results.json has one fold)")
    add_reader_args(p)
    p.add_argument("--per-action", type=int, default=15, help="when recording: demonstrations per action")
    p.add_argument("--preset", default="default",
                   help="base memory parameters: 'default', 'joint_angles' (the defaults for dimensions in one "
                   "unit, such as joint angles) or 'paper' (every choice as the paper writes it)")
    p.add_argument("--params", type=Path, help="JSON or TOML file of MemoryParams fields to override the preset")
    p.add_argument("--baselines", nargs="*", metavar="NAME",
                   help="baselines learned on the same folds (default: all of no_consolidation, hmm_per_concept, "
                   "dtw_1nn; none: --baselines with no name)")
    p.add_argument("--conditions", action="store_true",
                   help="run the conditions grid (fewer demonstrations, more variation, wrong reactions) for the "
                   "paper, default and joint_angles presets and the baselines instead")
    p.add_argument("--workers", type=int, default=2,
                   help="cores the folds are learned on, in parallel processes (one more process when the folds "
                        "do not divide evenly, so that no core idles through the last round)")
    p.set_defaults(run=run)


def _load_params(path: Path | None, preset: str):
    import tomllib

    from pydantic import ValidationError

    from cil.agents.memory.params import preset_params
    from cil.runtime.config import ConfigError

    if path is None:
        return preset_params(preset)
    text = path.read_text(encoding="utf-8")
    try:
        data = json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
        return preset_params(preset, **data)
    except (ValueError, ValidationError) as exc:
        raise ConfigError(f"{path}: invalid memory params: {exc}") from exc


def _record(per_action: int, seed: int, scale: float = 1.0, lesson=None):
    from cil.sim.recording import record_dataset

    started = time.perf_counter()
    print(f"recording {per_action} demonstrations per action (seed {seed}, variation x{scale:g}) ...", flush=True)
    dataset = record_dataset(per_action=per_action, seed=seed, variation_scale=scale, lesson=lesson)
    print(f"recorded {len(dataset)} demonstrations in {time.perf_counter() - started:.1f} s", flush=True)
    return dataset


def _check_names(args: argparse.Namespace) -> None:
    """--preset and --baselines name known things (checked here: importing them at start-up is slow)."""
    from cil.agents.memory.params import PRESETS
    from cil.experiment import BASELINE_NAMES
    from cil.runtime.config import ConfigError

    if args.preset not in PRESETS:
        raise ConfigError(f"--preset: unknown preset {args.preset!r}; use one of {sorted(PRESETS)}")
    args.baselines = list(BASELINE_NAMES) if args.baselines is None else args.baselines
    unknown = [n for n in args.baselines if n not in BASELINE_NAMES]
    if unknown:
        raise ConfigError(f"--baselines: unknown {unknown}; use any of {list(BASELINE_NAMES)}")
    seeds = args.seeds or [args.seed]
    if len(set(seeds)) != len(seeds):
        raise ConfigError(f"--seeds: each seed once, got {seeds}")


def _read(path: str, args: argparse.Namespace):
    from cil.datasets.cli import read_from_args

    dataset = read_from_args(path, args)
    print(f"dataset {path}: {len(dataset)} demonstrations of {len(dataset.joints)} joints at {dataset.rate_hz:g} Hz")
    return dataset


def _run_split(args: argparse.Namespace, params, started: float) -> int:
    """--test: the archive's own split, one fold."""
    from cil.datasets.cli import lesson_from_args
    from cil.datasets.read import is_rosbag
    from cil.experiment.run import run_split
    from cil.runtime.config import ConfigError

    if not args.dataset or args.seeds and len(args.seeds) > 1:
        raise ConfigError("--test goes with --dataset (the training set) and one --seed")
    if is_rosbag(Path(args.test)):
        raise ConfigError(f"--test {args.test}: a bag's ranges are --dataset's --labels; cut the held-out "
                          "demonstrations into a CSV folder or a .ts file, or pass one bag and let the folds split it")
    train, test = _read(args.dataset, args), _read(args.test, args)
    if train.joints != test.joints:
        raise ConfigError(f"--test {args.test}: joints {list(test.joints)}, --dataset's {list(train.joints)}; "
                          "pass a held-out set of the same joints")
    results = run_split(train, test, args.seeds[0] if args.seeds else args.seed, out_dir=args.out, params=params,
                        workers=args.workers, progress=lambda line: print(line, flush=True), baselines=args.baselines,
                        table=lesson_from_args(args))
    _print_results(args, results, started)
    return 0


def run(args: argparse.Namespace) -> int:
    from cil.datasets.cli import lesson_from_args

    started = time.perf_counter()
    _check_names(args)
    seeds = args.seeds or [args.seed]
    if args.conditions:
        return _run_conditions(args, seeds, started)
    params = _load_params(args.params, args.preset)
    if args.test:
        return _run_split(args, params, started)
    lesson = lesson_from_args(args)
    if args.dataset:
        datasets = {seed: _read(args.dataset.format(seed=seed), args) for seed in seeds}
    else:
        datasets = {}
        for seed in seeds:
            datasets[seed] = _record(args.per_action, seed, lesson=lesson)
            datasets[seed].save(args.out / ("dataset.npz" if len(seeds) == 1 else f"dataset-seed{seed}.npz"))
    from cil.experiment.run import run_seeds

    results = run_seeds(datasets, args.folds, out_dir=args.out, params=params, workers=args.workers,
                        progress=lambda line: print(line, flush=True), baselines=args.baselines, table=lesson)
    _print_results(args, results, started)
    return 0


def _print_results(args: argparse.Namespace, results: dict, started: float) -> None:
    print(f"{args.preset}: accuracy {100 * results['accuracy_mean']:.1f} +- {100 * results['accuracy_std']:.1f} %, "
          f"WM {results['wm_mean']:.1f} +- {results['wm_std']:.2f}, LTM {results['ltm_mean']:.1f} +- "
          f"{results['ltm_std']:.2f} over {len(results['folds'])} folds")
    for name, stats in results.get("baselines", {}).items():
        print(f"{name}: accuracy {100 * stats['accuracy_mean']:.1f} +- {100 * stats['accuracy_std']:.1f} %, "
              f"models kept {stats['models_kept_mean']:.1f}, recognition {stats['recognition_ms_mean']:.1f} ms")
    print(f"total {time.perf_counter() - started:.1f} s -> {args.out}/results.json")


def _run_conditions(args: argparse.Namespace, seeds: list[int], started: float) -> int:
    from cil.experiment.conditions import GRID, RULE_MODEL_SHARE, run_conditions
    from cil.runtime.config import ConfigError

    if args.dataset or args.test or args.params:
        raise ConfigError("--conditions records its own datasets (one per seed and variation scale) and runs the "
                          "presets: drop --dataset, --test and --params")
    scales = sorted({v for c in ("variation", "test_variation") for v in GRID[c]})
    datasets = {seed: {scale: _record(args.per_action, seed, scale) for scale in scales} for seed in seeds}
    summary = run_conditions(datasets, args.folds, out_dir=args.out, baselines=args.baselines, workers=args.workers,
                             progress=lambda line: print(line, flush=True))
    for condition, data in summary["conditions"].items():
        print(f"{condition} {data['values']}:")
        for name in summary["lines"]:
            accuracy = " ".join(f"{100 * a:5.1f}" for a in data[name]["accuracy_mean"])
            kept = " ".join(f"{k:5.1f}" for k in data[name]["models_kept_mean"])
            print(f"  {name:>16}: accuracy % {accuracy} | models kept {kept}")
    for name, rule in summary.get("rules", {}).items():
        print(f"{name} within {rule['points']:g} points of the best other line in {rule['cells_met']} of "
              f"{len(rule['cells'])} cells; behind by more:")
        for cell in (c for c in rule["cells"] if not c["met"]):
            print(f"  {cell['condition']} {cell['value']:g}: {100 * cell['accuracy']:.1f} % vs {cell['best']} "
                  f"{100 * cell['best_accuracy']:.1f} % ({cell['behind_points']:.1f} points)")
        if "models" in rule:
            models = rule["models"]
            print(f"models at 12 per action: {models['kept']:.1f} of no_consolidation's {models['no_consolidation']:.1f} "
                  f"({100 * models['share']:.0f} %, rule <= {100 * RULE_MODEL_SHARE:.0f} %: "
                  f"{'met' if models['met'] else 'not met'})")
    print(f"total {time.perf_counter() - started:.1f} s -> {args.out}/conditions.json, fig_conditions.png")
    return 0
