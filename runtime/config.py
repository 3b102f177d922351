"""System configuration: TOML files validated by pydantic.

A config names the namespace, how the Zenoh sessions connect, where Rerun data goes, and which
agents run with which params. Each agent's ``params`` table is validated by that agent's own
``Params`` model, so a typo in any field stops the launch with the file, the field path, what
was wrong and what is allowed.
"""

from __future__ import annotations

import importlib
import logging
import sys
import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from cil.runtime.agent import Agent
from cil.runtime.schemas import NAMESPACE_PATTERN
from cil.runtime.settings import RerunSettings, ZenohSettings


class ConfigError(ValueError):
    """A config file that cannot be used; the message says where and how to fix it."""


class RecordSettings(BaseModel):
    """``[record]``: record the run's bus traffic to an MCAP file in the run folder (``cil launch --record``)."""

    model_config = ConfigDict(extra="forbid")

    enabled: bool = False
    path: str = Field(default="bus.mcap", description="file, relative to the run folder")
    keys: list[str] = Field(default_factory=list, description="keys to record, relative to the namespace, "
                            "wildcards allowed; empty: every key of the namespace")
    compression: Literal["zstd", "lz4", "none"] = "zstd"
    chunk_size: int = Field(default=1 << 20, ge=1 << 12, description="bytes of messages per compressed chunk")
    queue_depth: int = Field(default=65536, ge=16, description="samples Zenoh holds for the recorder per "
                             "subscription; when full, lossless publishers wait (back-pressure), nothing is dropped")
    drop_lag_s: float = Field(default=1.0, gt=0, description="a sample of a droppable key (camera) this much "
                              "older than its Zenoh timestamp when the writer reaches it is dropped, and counted")


class RestartPolicy(BaseModel):
    model_config = ConfigDict(extra="forbid")

    max_restarts: int = Field(default=3, ge=0, description="restarts per agent before the run fails")
    backoff_s: float = Field(default=0.5, gt=0, description="first restart delay; doubles each time")
    backoff_max_s: float = Field(default=8.0, gt=0)


class TlsFiles(BaseModel):
    """PEM files for Zenoh's TLS links (``tls/HOST:PORT`` endpoints); relative paths: the config folder."""

    model_config = ConfigDict(extra="forbid")

    ca: Path = Field(description="certificate authority that signed the router's (and clients') certificates")
    cert: Path | None = Field(default=None, description="this side's certificate: the router's in [security], an "
                              "agent's own client certificate in [[agents]] (mutual TLS)")
    key: Path | None = Field(default=None, description="the private key of cert")
    mutual: bool = Field(default=False, description="in [security]: the router also asks every client for a "
                         "certificate signed by ca (mutual TLS)")

    @model_validator(mode="after")
    def _cert_and_key_together(self) -> "TlsFiles":
        if (self.cert is None) != (self.key is None):
            raise ValueError("tls needs both cert and key, or neither")
        return self


def tls_extra(ca: Path, cert: Path | None = None, key: Path | None = None, *, listen: bool = False,
              mutual: bool = False) -> dict[str, Any]:
    """Zenoh config paths for TLS: a listener presents cert/key; a client trusts ca (and, for
    mutual TLS, presents its own cert/key)."""
    extra: dict[str, Any] = {"transport/link/tls/root_ca_certificate": str(ca)}
    if cert is not None and key is not None:
        side = "listen" if listen else "connect"
        extra[f"transport/link/tls/{side}_certificate"] = str(cert)
        extra[f"transport/link/tls/{side}_private_key"] = str(key)
    if mutual:
        extra["transport/link/tls/enable_mtls"] = True
    return extra


class SecuritySettings(BaseModel):
    """Zenoh user/password authentication and deny-by-default access control at the launcher's router.

    With ``enabled``, every agent runs in client mode through the router (a router only filters
    what crosses it) and authenticates as its ``user`` from ``credentials``. The router allows
    each identity exactly what its agent's class declares (``runtime.access``); ``attach`` names
    the identities that may join later and the class each one attaches as; ``readers`` may watch
    every topic (a recorder, ``cil status``). Any other identity can connect and do nothing.
    """

    model_config = ConfigDict(extra="forbid")

    enabled: bool = False
    credentials: Path | None = Field(default=None, description="'user:password' per line; relative: config folder")
    launcher_user: str = Field(default="launcher", description="the router's own identity in credentials")
    attach: dict[str, str] = Field(
        default_factory=dict, description="identity -> agent class it may attach as (package.module:Class), with "
        "that class's permissions under the agent name = the identity")
    readers: list[str] = Field(default_factory=list, description="identities that may subscribe to every topic, "
                               "watch liveliness and ask agents/<agent>; they can publish nothing")
    tls: TlsFiles | None = Field(default=None, description="TLS on the router's links: its cert/key and the CA "
                                 "every agent trusts; zenoh.listen endpoints must then be tls/HOST:PORT")

    @field_validator("attach")
    @classmethod
    def _moved_classes(cls, attach: dict[str, str]) -> dict[str, str]:
        return {user: current_class_path(path) for user, path in attach.items()}

    @model_validator(mode="before")
    @classmethod
    def _publishers_are_gone(cls, data: Any) -> Any:
        if isinstance(data, dict) and "publishers" in data:
            raise ValueError("security.publishers is gone: each identity may now do exactly what its agent's class "
                             "declares; name extra identities in security.attach = { <user> = '<package.module:Class>' }"
                             " (see docs/security.md)")
        return data

    @model_validator(mode="after")
    def _needs_credentials(self) -> "SecuritySettings":
        if self.enabled and self.credentials is None:
            raise ValueError("security.enabled needs credentials = '<file of user:password lines>'")
        return self


def read_credentials(path: Path) -> dict[str, str]:
    """The user -> password dictionary (the format Zenoh's usrpwd ``dictionary_file`` reads)."""
    users = {}
    try:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read credentials: {exc.strerror}") from exc
    for number, line in enumerate(lines, 1):
        if line.strip():
            user, sep, password = line.partition(":")
            if not sep or not user or not password:
                raise ConfigError(f"{path}:{number}: expected user:password")
            users[user] = password
    return users


def credentials_extra(user: str, password: str, dictionary: Path | None = None) -> dict[str, Any]:
    extra: dict[str, Any] = {"transport/auth/usrpwd/user": user, "transport/auth/usrpwd/password": password}
    if dictionary is not None:
        extra["transport/auth/usrpwd/dictionary_file"] = str(dictionary)
    return extra


class AgentSpec(BaseModel):
    """One agent to run: a unique name, the class to import, its params."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field(pattern=r"^[A-Za-z0-9_\-]+$", description="unique; letters, digits, _ and -")
    cls: str = Field(alias="class", pattern=r"^[\w.]+:\w+$", description="import path package.module:Class")

    @field_validator("cls")
    @classmethod
    def _moved_class(cls, path: str) -> str:
        return current_class_path(path)
    params: dict[str, Any] = Field(default_factory=dict)
    ends_run: bool = Field(default=False, description="the run ends once every such agent has finished")
    restart: bool = Field(default=True, description="restart this agent when it crashes")
    user: str | None = Field(default=None, description="its identity in security.credentials")
    tls: TlsFiles | None = Field(default=None, description="its own TLS files (client certificate for mutual "
                                 "TLS, or another CA); default: security.tls")
    namespace: str | None = Field(
        default=None, pattern=NAMESPACE_PATTERN, description="its key namespace, e.g. one robot of a fleet; default: "
        "the config's. Its files go to the sub-folder <run folder>/<namespace>")


class LaunchSettings(BaseModel):
    model_config = ConfigDict(extra="forbid")

    processes: Literal["separate", "single", "namespace"] = Field(
        default="separate", description="separate: one spawned OS process per agent; single: all in the launcher's; "
        "namespace: one process per namespace (a robot's agents share one, a crash restarts them together)"
    )
    restart: RestartPolicy = Field(default_factory=RestartPolicy)
    shutdown_timeout_s: float = Field(default=4.0, gt=0, le=30)
    max_run_s: float | None = Field(default=None, gt=0, description="fail the run if it takes longer")
    stay: bool = Field(default=False, description="once the run has ended (and said so on run/state), keep the "
                       "agents that are still up serving until SIGINT/SIGTERM, e.g. memories to transfer from "
                       "(`cil launch --stay`)")
    gil_switch_ms: float = Field(
        default=1.0, gt=0, le=100, description="how soon a thread of an agent process waiting for the GIL gets it "
        "(sys.setswitchinterval; Python's own is 5 ms): short keeps each loop answering while worker threads compute "
        "(runtime/interpreter.py)")
    freeze_heap: bool = Field(
        default=True, description="once a process's agents are up, freeze what it holds out of full garbage "
        "collections (gc.freeze), which otherwise stall every thread for tens of ms (runtime/interpreter.py)")


class SystemConfig(BaseModel):
    """The whole system as a TOML file describes it."""

    model_config = ConfigDict(extra="forbid")

    namespace: str = Field(default="cil", pattern=NAMESPACE_PATTERN)
    zenoh: ZenohSettings = Field(default_factory=ZenohSettings)
    rerun: RerunSettings = Field(default_factory=RerunSettings)
    launch: LaunchSettings = Field(default_factory=LaunchSettings)
    security: SecuritySettings = Field(default_factory=SecuritySettings)
    record: RecordSettings = Field(default_factory=RecordSettings)
    shared: dict[str, Any] = Field(
        default_factory=dict, description="params given once for the whole system: each goes to every agent whose "
        "Params has a field of that name and that does not set it itself (a file every agent reads, a seed)")
    agents: list[AgentSpec] = Field(default_factory=list)

    @model_validator(mode="after")
    def _names_unique(self) -> "SystemConfig":
        labels = [self.label(a) for a in self.agents]
        dupes = sorted({n for n in labels if labels.count(n) > 1})
        if dupes:
            raise ValueError(f"agent names must be unique, repeated: {dupes} (a name may repeat in another namespace)")
        others = sorted({self.namespace_of(a) for a in self.agents} - {self.namespace})
        if self.security.enabled and others:
            raise ValueError(f"security.enabled protects the config's namespace {self.namespace!r} only; agents use "
                             f"{others}: run one config per namespace, or leave agents' namespace unset")
        return self

    def namespace_of(self, spec: AgentSpec) -> str:
        return spec.namespace or self.namespace

    def label(self, spec: AgentSpec) -> str:
        """How the launcher names an agent: its name, prefixed by its namespace when not the config's."""
        namespace = self.namespace_of(spec)
        return spec.name if namespace == self.namespace else f"{namespace}/{spec.name}"


#: The top-level packages cil installed before everything moved under ``cil.`` (issue 20): a config
#: or run folder that still names ``agents.body.agent:BodyAgent`` gets ``cil.agents.body.agent:BodyAgent``.
MOVED_PACKAGES = frozenset({"runtime", "agents", "behaviours", "sim", "signals", "experiment", "config"})
_warned_moved: set[str] = set()


def current_class_path(path: str) -> str:
    """``path`` with a pre-``cil.`` package name replaced by its new one, warning once per path."""
    if path.partition(".")[0].partition(":")[0] not in MOVED_PACKAGES:
        return path
    new = f"cil.{path}"
    if path not in _warned_moved:
        _warned_moved.add(path)
        logging.getLogger(__name__).warning("%r is now %r: the old name works for now, use the new one",
                                                path, new)
    return new


#: Folders a user's own modules are imported from (``cil attach``/``cil launch`` ``--path``, by
#: default the working directory), first on ``sys.path``; named when a class is not found.
_user_folders: list[Path] = []


def import_from(folders: list[Path]) -> None:
    """Let ``import_class`` find modules in ``folders`` (a user's agents, outside any installed
    package), ahead of the installed ones as Python puts a script's own folder. Spawned agent
    processes inherit ``sys.path``, so they find the same classes."""
    for folder in reversed([f.resolve() for f in folders]):
        if not folder.is_dir():
            raise ConfigError(f"--path {folder}: no such folder")
        if str(folder) not in sys.path:
            sys.path.insert(0, str(folder))
        if folder not in _user_folders:
            _user_folders.insert(0, folder)


def add_path_arg(parser: Any, what: str) -> None:
    """A command's ``--path DIR`` (repeatable), for ``import_from(args.path or [Path.cwd()])``."""
    parser.add_argument("--path", action="append", type=Path, default=[], metavar="DIR",
                        help=f"a folder to import {what} from (repeatable; default: the current directory)")


def import_class(path: str) -> type:
    """Import ``package.module:Class``; errors say which part was not found, where, and the fix."""
    module_name, _, attr = path.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        raise ConfigError(_not_found(path, module_name, exc.name or module_name)) from exc
    except ImportError as exc:
        raise ConfigError(f"cannot import module {module_name!r} (from {path!r}): {exc}") from exc
    try:
        return getattr(module, attr)
    except AttributeError as exc:
        raise ConfigError(f"module {module_name!r} has no class {attr!r} (from {path!r}; the module is "
                          f"{module.__file__})") from exc


def _not_found(path: str, module_name: str, missing: str) -> str:
    """Why ``module_name`` was not found: its top package nowhere, one of its modules missing, or
    something it imports missing."""
    top = module_name.partition(".")[0]
    where = f"in {', '.join(map(str, _user_folders))} or on sys.path" if _user_folders else "on sys.path"
    if missing == top:
        return (f"no module {top!r} {where} (from {path!r}): run from the folder that holds {top}/ "
                f"(or {top}.py), or pass --path FOLDER, or pip install the package that provides it")
    parent, _, leaf = missing.rpartition(".")
    if f"{module_name}.".startswith(f"{missing}."):
        folders = ", ".join(importlib.import_module(parent).__path__)
        return f"package {parent!r} ({folders}) has no module {leaf!r} (from {path!r})"
    return (f"module {module_name!r} (from {path!r}) imports {missing!r}, which is not found: install it, or "
            "put it beside that module")


def _describe(exc: ValidationError, source: str, prefix: str = "") -> str:
    lines = [f"{source}: invalid configuration"]
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"]) or "<root>"
        if prefix:
            loc = f"{prefix}.{loc}"
        allowed = ""
        ctx = err.get("ctx") or {}
        if "pattern" in ctx:
            allowed = f" (must match {ctx['pattern']})"
        got = err.get("input")
        got_text = "" if isinstance(got, dict) else f"; got {got!r}"
        lines.append(f"  {loc}: {err['msg']}{allowed}{got_text}")
    return "\n".join(lines)


def validate_agent_params(spec: AgentSpec, source: str, index: int) -> BaseModel:
    """Validate ``spec.params`` with the agent class's own ``Params`` model."""
    agent_cls = import_class(spec.cls)
    params_model: type[BaseModel] = getattr(agent_cls, "Params", None) or BaseModel
    try:
        return params_model.model_validate(spec.params)
    except ValidationError as exc:
        raise ConfigError(_describe(exc, source, prefix=f"agents[{index}] ({spec.name}).params")) from exc


def _check_identities(cfg: SystemConfig, users: dict[str, str], source: str) -> None:
    """Attach and reader identities must exist; attach classes must be agent classes; TLS needs tls/ endpoints."""
    security = cfg.security
    for user, cls_path in security.attach.items():
        if user not in users:
            raise ConfigError(f"{source}: security.attach.{user}: no such user in {security.credentials}")
        try:
            agent_cls = import_class(cls_path)
        except ConfigError as exc:
            raise ConfigError(f"{source}: security.attach.{user}: {exc}") from exc
        if not (isinstance(agent_cls, type) and issubclass(agent_cls, Agent)):
            raise ConfigError(f"{source}: security.attach.{user}: {cls_path} is not an agent class")
    for user in security.readers:
        if user not in users:
            raise ConfigError(f"{source}: security.readers: {user!r} is not in {security.credentials}")
    if security.tls is not None:
        if security.tls.cert is None:
            raise ConfigError(f"{source}: security.tls needs cert and key: the router's certificate")
        plain = [ep for ep in cfg.zenoh.listen if not ep.startswith("tls/")]
        if plain:
            raise ConfigError(f"{source}: zenoh.listen {plain}: with security.tls every endpoint must be "
                              "tls/HOST:PORT (e.g. tls/127.0.0.1:7447)")


def parse_config(data: dict[str, Any], source: str = "<config>") -> SystemConfig:
    """Validate a config mapping, every agent's params, and what each agent's class checks of them
    (``Agent.check``: every problem of every agent at once); raise ConfigError naming the field."""
    try:
        cfg = SystemConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_describe(exc, source)) from exc
    if cfg.security.enabled:
        users = read_credentials(cfg.security.credentials)
        for index, spec in enumerate(cfg.agents):
            if spec.user not in users:
                raise ConfigError(f"{source}: agents[{index}] ({spec.name}).user: {spec.user!r} is not in "
                                  f"{cfg.security.credentials}; security.enabled needs every agent's user there")
        if cfg.security.launcher_user not in users:
            raise ConfigError(f"{source}: security.launcher_user {cfg.security.launcher_user!r} is not in "
                              f"{cfg.security.credentials}")
        _check_identities(cfg, users, source)
    problems: list[str] = []
    taken: set[str] = set()
    for index, spec in enumerate(cfg.agents):
        where = f"agents[{index}] ({spec.name})"
        try:
            agent_cls = import_class(spec.cls)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {where}.class: {exc}") from exc
        if not (isinstance(agent_cls, type) and issubclass(agent_cls, Agent)):
            raise ConfigError(f"{source}: {where}.class: {spec.cls} is not an agent class (a subclass of "
                              "cil.runtime.agent.Agent)")
        given, known = _give_shared(cfg.shared, spec, agent_cls)
        taken |= known
        params = validate_agent_params(spec, source, index)
        for problem in agent_cls.check(params):
            # a shared value's problem is the config's, said once, not once per agent that takes it
            text = (f"shared.{problem.field}: {problem.what}\n    fix: {problem.fix}" if problem.field in given
                    else problem.describe(where))
            problems += [] if text in problems else [text]
    unused = sorted(set(cfg.shared) - taken)
    if unused:
        raise ConfigError(f"{source}: shared: {unused} are fields of no agent's params here: remove them, or name "
                          "the field as the agents' params do")
    if problems:
        raise ConfigError(f"{source}: {len(problems)} problem(s) found before start\n  "
                          + "\n  ".join(problems))
    return cfg


def _give_shared(shared: dict[str, Any], spec: AgentSpec, agent_cls: type) -> tuple[set[str], set[str]]:
    """Put each shared value the agent's Params has a field for and the agent does not set into its
    params (so the launched process gets it as its own). The names given, and the names it has."""
    fields = getattr(getattr(agent_cls, "Params", None), "model_fields", {})
    known = {name for name in shared if name in fields}
    given = {name for name in known if name not in spec.params}
    spec.params.update({name: shared[name] for name in given})
    return given, known


def load_config(path: str | Path, overrides: dict[str, Any] | None = None) -> SystemConfig:
    """A config file, checked whole: its structure, its credentials and every agent's params.
    ``overrides`` (dotted field -> value, e.g. ``{"zenoh.listen": ["tcp/127.0.0.1:7447"]}``: the
    command line's) replace the file's values before validation, so they are checked exactly as the
    file's own."""
    return parse_config(_read_toml(Path(path), overrides), str(path))


def read_structure(path: str | Path) -> SystemConfig:
    """A config file's structure only (no credentials read, no params checked): what a tool that
    needs only its agents and classes reads, e.g. `cil keys secure` without the secure system's secrets."""
    try:
        return SystemConfig.model_validate(_read_toml(Path(path)))
    except ValidationError as exc:
        raise ConfigError(_describe(exc, str(path))) from exc


def system_classes(cfg: SystemConfig) -> list[type]:
    """Every agent class a system may run: its agents' and its ``security.attach`` identities', each once."""
    return [import_class(path) for path in dict.fromkeys([s.cls for s in cfg.agents] + [*cfg.security.attach.values()])]


def _read_toml(path: Path, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config: {exc.strerror}") from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from exc
    for dotted, value in (overrides or {}).items():
        _override(data, dotted, value, path)
    _resolve_paths(data, path.resolve().parent)
    return data


def _override(data: dict[str, Any], dotted: str, value: Any, path: Path) -> None:
    """Set ``dotted`` (``shared.x``, ``agents.<name>.params.x``: an array of tables is entered by
    its entries' ``name``) to ``value``; a key that leads nowhere is a ConfigError naming it."""
    node: Any = data
    *parents, leaf = dotted.split(".")
    for depth, part in enumerate(parents):
        where = ".".join(parents[: depth + 1])
        if isinstance(node, list):
            named = [entry for entry in node if isinstance(entry, dict) and entry.get("name") == part]
            if not named:
                names = [entry.get("name") for entry in node if isinstance(entry, dict)]
                raise ConfigError(f"{path}: --set {dotted}: no entry named {part!r} at {where}; names: {names}")
            node = named[0]
        elif isinstance(node, dict):
            node = node.setdefault(part, {})
        if not isinstance(node, (dict, list)):
            raise ConfigError(f"{path}: --set {dotted}: {where} is a value, not a table")
    if not isinstance(node, dict):
        raise ConfigError(f"{path}: --set {dotted}: {'.'.join(parents)} is an array: name an entry of it")
    node[leaf] = value


def _resolve_paths(data: dict[str, Any], folder: Path) -> None:
    """Credentials and TLS files given relative to the config file are found beside it; ``~`` is home."""
    def resolve(table: Any, *names: str) -> None:
        if isinstance(table, dict):
            for name in names:
                if isinstance(table.get(name), str):
                    path = Path(table[name]).expanduser()  # "~/.config/cil/...": a shipped config's files
                    table[name] = str(path if path.is_absolute() else folder / path)

    security = data.get("security")
    if isinstance(security, dict):
        resolve(security, "credentials")
        resolve(security.get("tls"), "ca", "cert", "key")
    for spec in data.get("agents", []) if isinstance(data.get("agents"), list) else []:
        if isinstance(spec, dict):
            resolve(spec.get("tls"), "ca", "cert", "key")
