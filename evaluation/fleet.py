"""A fleet's results: per robot what it was taught, what it imported and how well it does.

Pure but for the files it writes: given each robot's episode result (``evaluation.folds``), what
it was taught and imported, write ``fleet.json`` and ``fleet_protosymbols.png`` (the proto-symbol
space of every robot after the exchange, one panel each, one colour per concept throughout).
fleet.json names every concept by its name in the concept table (``anger``), never by the effect
a robot perceives of it (``angry``).
"""

from __future__ import annotations

import json
from pathlib import Path

from cil.evaluation.report import protosymbol_panel, pyplot


def robot_summary(namespace: str, taught: int, taught_concepts: list[str], imported_from: dict[str, list[str]],
                  fold: dict, concept_of_effect: dict[str, str]) -> dict:
    """One robot's entry of fleet.json from its episode result."""
    regeneration = fold["regeneration"]
    return {
        "namespace": namespace,
        "taught": taught,
        "taught_concepts": taught_concepts,
        "imported_from": imported_from,
        "accuracy": fold["accuracy"],
        "n_test": fold["n_test"],
        "wm_size": fold["wm_size"],
        "ltm_size": fold["ltm_size"],
        "prototypes_per_concept": fold["prototypes_per_concept"],
        "regeneration_success_rate": (sum(r["success"] for r in regeneration.values()) / len(regeneration)
                                      if regeneration else 0.0),
        "regeneration": regeneration,
        "prototype_concepts": [concept_of_effect[e] for e in fold["prototype_effects"]],
        "prototype_distances": fold["prototype_distances"],
    }


def write_fleet(robots: list[dict], out_dir: Path, concept_of_effect: dict[str, str], extra: dict) -> dict:
    """fleet.json (``{"robots": [...], **extra}``) and fleet_protosymbols.png in ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    plt = pyplot()
    fig = plt.figure(figsize=(5 * len(robots), 4.5))
    for k, robot in enumerate(robots, 1):
        ax = fig.add_subplot(1, len(robots), k, projection="3d")
        mds = protosymbol_panel(ax, robot["prototype_concepts"], robot["prototype_distances"],
                                {c: e for e, c in concept_of_effect.items()})
        robot["mds_fit"] = mds["fit"]
        ax.set_title(f"{robot['namespace']}: {robot['ltm_size']} prototypes, accuracy {robot['accuracy']:.0%}",
                     fontsize=10)
    fig.suptitle("Proto-symbol space of each robot after the exchange (classical MDS of eq. 9)")
    fig.tight_layout()
    fig.savefig(out_dir / "fleet_protosymbols.png", dpi=110)
    plt.close(fig)
    results = {"robots": robots, **extra}
    (out_dir / "fleet.json").write_text(json.dumps(results, indent=2), encoding="utf-8")
    return results
