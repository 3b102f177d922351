"""Where `cil launch CONFIG` finds CONFIG: a path, or the name of a config shipped with cil.

The shipped configs are package data of the ``config`` package (``config/*.toml`` in the
checkout), so ``cil launch default`` works from any directory after ``pip install .``, not
only from the checkout; a path still works as it always did.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from cil.runtime.config import ConfigError

SHIPPED_PACKAGE = "cil.config"


def shipped_configs() -> dict[str, Path]:
    """Name (file stem) -> path of every config shipped with cil."""
    root = Path(str(resources.files(SHIPPED_PACKAGE)))
    return {p.stem: p for p in sorted(root.glob("*.toml"))}


def resolve_config(name_or_path: str | Path) -> Path:
    """An existing file as given; else the shipped config of that name (``default``, ``paper.toml``)."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    shipped = shipped_configs()
    name = path.stem if path.suffix == ".toml" and path.parent == Path(".") else str(name_or_path)
    if name in shipped:
        return shipped[name]
    raise ConfigError(f"{name_or_path}: no such config file, and no shipped config of that name "
                      f"(shipped: {', '.join(shipped)}; see cil launch --list)")
