"""Arrays an agent derives from its parameters and code alone, kept on disk between its starts.

Some agents compute the same thing at every start: a model trained on data they generate with a
fixed seed, recordings of a simulation they run for themselves. The result depends on nothing but
the parameters and the code that computes it, so a second start can read the first one's from a
file (milliseconds instead of seconds) and get the same arrays to the bit. The file is named by a
digest of the parameters (as canonical JSON), of every file of the packages that compute it, and
of the versions of the libraries it uses: a change to any of them is another file, so a stale
result is never read. A file that cannot be read is computed again and replaced; a folder that
cannot be written only costs the time; of each kind of result, the files used last are kept.

Where: ``$CIL_CACHE_DIR`` if set (empty: no cache), else ``$XDG_CACHE_HOME/cil``, else
``~/.cache/cil``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import importlib.metadata
import importlib.util
import json
import logging
import os
import tempfile
import zipfile
from collections.abc import Callable, Mapping, Sequence
from functools import lru_cache
from pathlib import Path

import numpy as np
from pydantic import BaseModel

CACHE_DIR_ENV = "CIL_CACHE_DIR"
#: files kept per kind of result, the ones used last (each up to a few MB)
KEPT_PER_KIND = 8
#: what the digest leaves out of a package's folder (bytecode the interpreter writes)
_SKIPPED_DIRS = {"__pycache__"}

log = logging.getLogger(__name__)


def cache_dir() -> Path | None:
    """The folder the cache is in, None when ``$CIL_CACHE_DIR`` is set empty."""
    if CACHE_DIR_ENV in os.environ:
        given = os.environ[CACHE_DIR_ENV]
        return Path(given).expanduser() if given else None
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "cil"


@lru_cache(maxsize=None)
def code_digest(packages: tuple[str, ...]) -> str:
    """A digest of every file (path and bytes) in the folders of ``packages``, imported or not."""
    digest = hashlib.sha256()
    for package in sorted(packages):
        spec = importlib.util.find_spec(package)
        if spec is None or not spec.submodule_search_locations:
            raise ValueError(f"{package}: not an installed package")
        for folder in sorted(spec.submodule_search_locations):
            for root, dirs, files in os.walk(folder):
                dirs[:] = sorted(d for d in dirs if d not in _SKIPPED_DIRS)
                for name in sorted(files):
                    path = Path(root, name)
                    digest.update(f"{package}:{path.relative_to(folder).as_posix()}\0".encode())
                    digest.update(path.read_bytes())
    return digest.hexdigest()


def _jsonable(value: object) -> object:
    if isinstance(value, BaseModel):
        return value.model_dump(mode="json")
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.asdict(value)
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"the cache cannot key on a {type(value).__name__}: {value!r}")


@lru_cache(maxsize=None)
def library_version(module: str) -> str:
    """The installed version of the library imported as ``module``, from its distribution's metadata
    (never by importing it: an import can take seconds, or print)."""
    try:
        return importlib.metadata.version(module)
    except importlib.metadata.PackageNotFoundError:
        pass
    distributions = sorted(set(importlib.metadata.packages_distributions().get(module, ())))
    if not distributions:
        raise ValueError(f"{module}: no installed distribution provides it")
    return ",".join(f"{name}=={importlib.metadata.version(name)}" for name in distributions)


def cache_key(kind: str, spec: object, packages: Sequence[str], libraries: Sequence[str] = ()) -> str:
    """The file name (without folder) of what ``spec`` gives, computed by ``packages``' code with
    ``libraries`` (module names) at their installed versions."""
    versions = {name: library_version(name) for name in sorted(libraries)}
    text = json.dumps({"spec": spec, "libraries": versions}, sort_keys=True, default=_jsonable)
    digest = hashlib.sha256(f"{code_digest(tuple(packages))}\0{text}".encode()).hexdigest()
    return f"{kind}-{digest[:32]}.npz"


def cached_arrays(kind: str, spec: object, build: Callable[[], Mapping[str, np.ndarray]],
                  packages: Sequence[str], libraries: Sequence[str] = ()) -> dict[str, np.ndarray]:
    """``build()``'s arrays, read from the cache when an earlier call with the same key wrote them.

    ``kind`` names the result (a file name prefix), ``spec`` is everything of the parameters the
    result depends on (JSON-able: pydantic models, dataclasses, paths and arrays are turned into
    JSON), ``packages`` the packages whose code computes it (all their files are digested) and
    ``libraries`` the modules of the libraries whose versions matter.
    """
    folder = cache_dir()
    if folder is None:
        return dict(build())
    path = folder / cache_key(kind, spec, packages, libraries)
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except FileNotFoundError:
        pass
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        log.warning("%s: unreadable (%s); computing it again", path, exc)
    else:
        with contextlib.suppress(OSError):  # a folder others keep may be read-only
            os.utime(path)  # used last: what ``_prune`` keeps
        return arrays
    arrays = dict(build())
    written: Path | None = None
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=f".{kind}-", suffix=".tmp", delete=False) as file:
            written = Path(file.name)
            np.savez(file, **arrays)
        os.replace(written, path)  # whole or not at all, for a reader starting meanwhile
    except OSError as exc:
        log.warning("%s: not kept (%s); each start computes it", path, exc)
        if written is not None:
            written.unlink(missing_ok=True)
    else:
        with contextlib.suppress(OSError):
            _prune(folder, kind)
    return arrays


def _prune(folder: Path, kind: str) -> None:
    """Keep the ``KEPT_PER_KIND`` files of ``kind`` used last: each change of code or parameters
    writes another file, and a developer's folder would otherwise grow with every commit."""
    used = []
    for path in folder.glob(f"{kind}-*.npz"):
        with contextlib.suppress(FileNotFoundError):  # another process pruned it meanwhile
            used.append((path.stat().st_mtime, path))
    for _, stale in sorted(used, reverse=True)[KEPT_PER_KIND:]:
        stale.unlink(missing_ok=True)
