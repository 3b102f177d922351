"""Where `cil launch CONFIG` finds CONFIG: a path, or the name of a config an installed package ships.

A package ships configs by naming one of its packages under the entry-point group ``cil.configs``
(``runtime.plugins``): every ``*.toml`` there is a config, found by its file stem from any
directory after ``pip install``, not only from a checkout (cil's own are ``cil.config``'s:
``cil launch default``). A path still works as it always did.
"""

from __future__ import annotations

from collections import Counter
from importlib import resources
from pathlib import Path

from cil.runtime.config import ConfigError
from cil.runtime.plugins import CONFIGS_GROUP, broken, entry_points


def shipped_configs() -> dict[str, Path]:
    """Name -> path of every config an installed package ships: its file stem, or, for a stem that
    several packages ship, ``<entry point>:<stem>`` for each (``cil launch tally:default``)."""
    found: list[tuple[str, Path]] = []
    for ep in entry_points(CONFIGS_GROUP):
        try:
            root = Path(str(resources.files(ep.value)))
        except Exception as exc:  # a package that is gone or fails to import
            raise ConfigError(f"shipped configs: {broken(ep, exc).reason()}") from exc
        found += [(ep.name, path) for path in sorted(root.glob("*.toml"))]
    stems = Counter(path.stem for _, path in found)
    return {path.stem if stems[path.stem] == 1 else f"{owner}:{path.stem}": path for owner, path in found}


def resolve_config(name_or_path: str | Path) -> Path:
    """An existing file as given; else the shipped config of that name (``default``, ``paper.toml``)."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    shipped = shipped_configs()
    name = path.stem if path.suffix == ".toml" and path.parent == Path(".") else str(name_or_path)
    if name in shipped:
        return shipped[name]
    same = [other for other in shipped if other.partition(":")[2] == name]
    if same:
        raise ConfigError(f"{name_or_path}: several installed packages ship a config of that name: say which, "
                          f"{' or '.join(same)}")
    raise ConfigError(f"{name_or_path}: no such config file, and no shipped config of that name "
                      f"(shipped: {', '.join(shipped)}; see cil launch --list)")
