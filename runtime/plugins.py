"""What installed packages add to cil: subcommands and shipped configs, found by entry point.

The framework's CLI imports none of its plugins (as ``ros2cli`` finds its verbs): a package adds
a command under the entry-point group ``cil.commands`` (``name = "module:register"``, the name
being the command it adds; ``register(subparsers)`` adds its parser and ``set_defaults(run=...)``,
a function of the parsed arguments returning the exit status) and configs under ``cil.configs``
(``name = "package"``, every ``*.toml`` of that package is a config ``cil launch NAME`` finds).

A plugin that fails to load or to register takes only itself down: its command stays listed, and
running it says which entry point failed and how; every other command works.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass
from importlib import metadata
from typing import Any

COMMANDS_GROUP = "cil.commands"
CONFIGS_GROUP = "cil.configs"
#: exit status of a command whose plugin could not be loaded
EXIT_BROKEN_PLUGIN = 2


@dataclass(frozen=True)
class BrokenPlugin:
    """An entry point that could not be used, and why."""

    group: str
    name: str
    value: str
    distribution: str
    error: str

    def reason(self) -> str:
        return (f"entry point {self.name} = {self.value!r} (group {self.group}, from {self.distribution}) failed: "
                f"{self.error}; reinstall {self.distribution}, or uninstall it to drop the command")


def entry_points(group: str) -> list[metadata.EntryPoint]:
    """The entry points of ``group``, by name (a deterministic order for help and lookups)."""
    return sorted(metadata.entry_points(group=group), key=lambda ep: ep.name)


def broken(ep: metadata.EntryPoint, exc: BaseException) -> BrokenPlugin:
    dist = ep.dist.name if ep.dist is not None else "an unknown distribution"
    return BrokenPlugin(ep.group, ep.name, ep.value, dist, f"{type(exc).__name__}: {exc}")


def register_commands(sub: Any) -> list[BrokenPlugin]:
    """Add every installed ``cil.commands`` plugin's commands to ``sub`` (argparse subparsers)."""
    failures = []
    for ep in entry_points(COMMANDS_GROUP):
        before = set(sub.choices)
        try:
            ep.load()(sub)
        except Exception as exc:  # any failure of foreign code: report it, keep the other commands
            failure = broken(ep, exc)
            failures.append(failure)
            for name in set(sub.choices) - before:  # what it added before failing cannot run
                sub.choices[name].set_defaults(run=_refuse(failure))
            if ep.name not in sub.choices:
                _stand_in(sub, failure)
    return failures


def _stand_in(sub: Any, failure: BrokenPlugin) -> None:
    """A command in place of one whose plugin failed: listed, and saying why when run. Its prefix
    character is one no argument starts with, so it takes any arguments without refusing them."""
    p = sub.add_parser(failure.name, help="(not available: its plugin failed to load, run it to see why)",
                       add_help=False, prefix_chars="\0")
    p.add_argument("ignored", nargs="*")
    p.set_defaults(run=_refuse(failure))


def _refuse(failure: BrokenPlugin) -> Callable[[argparse.Namespace], int]:
    def run(args: argparse.Namespace) -> int:
        import sys

        print(f"cil {failure.name}: {failure.reason()}", file=sys.stderr)
        return EXIT_BROKEN_PLUGIN

    return run
