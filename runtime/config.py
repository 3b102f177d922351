"""System configuration: TOML files validated by pydantic, and the Zenoh config built from them.

A config names the namespace, how the Zenoh sessions connect, where Rerun data goes, and which
agents run with which params. Each agent's ``params`` table is validated by that agent's own
``Params`` model, so a typo in any field stops the launch with the file, the field path, what
was wrong and what is allowed.
"""

from __future__ import annotations

import importlib
import json
import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

import zenoh


class ConfigError(ValueError):
    """A config file that cannot be used; the message says where and how to fix it."""


class ZenohSettings(BaseModel):
    model_config = ConfigDict(extra="forbid")

    mode: Literal["peer", "client", "router"] = Field(
        default="peer", description="peer: direct links; client: through a router (cil router)"
    )
    listen: list[str] = Field(default_factory=list, description="endpoints to listen on, e.g. tcp/127.0.0.1:0")
    peer_listen: list[str] = Field(
        default_factory=lambda: ["tcp/127.0.0.1:0"],
        description="where each peer-mode agent listens, so that peers link directly (gossip): a router "
        "does not forward between peers. Agents on other machines use client mode through `cil router`.",
    )
    connect: list[str] = Field(default_factory=list, description="endpoints to connect to, e.g. tcp/10.0.0.2:7447")
    multicast_scouting: bool = Field(default=False, description="discover peers by UDP multicast on the LAN")
    extra: dict[str, Any] = Field(
        default_factory=dict,
        description="raw Zenoh config paths -> values (e.g. 'transport/auth/usrpwd/user'), applied last",
    )

    @field_validator("listen", "connect")
    @classmethod
    def _endpoints_have_protocol(cls, endpoints: list[str]) -> list[str]:
        for ep in endpoints:
            if "/" not in ep:
                raise ValueError(f"endpoint {ep!r} needs a protocol, e.g. 'tcp/127.0.0.1:7447'")
        return endpoints


class RerunSettings(BaseModel):
    model_config = ConfigDict(extra="forbid")

    sink: Literal["off", "save", "serve", "connect"] = "save"
    path: str = Field(default="recording.rrd", description="for sink='save': file, relative to the run folder")
    url: str = Field(default="rerun+http://127.0.0.1:9876/proxy", description="for sink='connect'")
    serve_port: int = Field(default=9876, ge=1, le=65535, description="for sink='serve'")
    serve_bind: str = Field(default="127.0.0.1", description="for sink='serve': address the server listens on "
                            "(loopback unless told otherwise, e.g. '0.0.0.0' for viewers on other machines)")


class RecordSettings(BaseModel):
    """``[record]``: record the run's bus traffic to an MCAP file in the run folder (``cil launch --record``)."""

    model_config = ConfigDict(extra="forbid")

    enabled: bool = False
    path: str = Field(default="bus.mcap", description="file, relative to the run folder")
    keys: list[str] = Field(default_factory=list, description="keys to record, relative to the namespace, "
                            "wildcards allowed; empty: every key of the namespace")
    compression: Literal["zstd", "lz4", "none"] = "zstd"
    chunk_size: int = Field(default=1 << 20, ge=1 << 12, description="bytes of messages per compressed chunk")
    drop_backlog: int = Field(default=2000, ge=1, description="samples waiting to be written beyond which "
                              "droppable keys (camera) are dropped, counted in the file")
    max_backlog: int = Field(default=500_000, ge=1, description="samples waiting beyond which lossless keys "
                             "wait (back-pressure on their publishers) instead of being dropped")


class RestartPolicy(BaseModel):
    model_config = ConfigDict(extra="forbid")

    max_restarts: int = Field(default=3, ge=0, description="restarts per agent before the run fails")
    backoff_s: float = Field(default=0.5, gt=0, description="first restart delay; doubles each time")
    backoff_max_s: float = Field(default=8.0, gt=0)


class SecuritySettings(BaseModel):
    """Zenoh's own user/password authentication and access control, enforced by the launcher's router.

    With ``enabled``, every agent runs in client mode through the router (a router only filters
    what crosses it), authenticates as its ``user`` from ``credentials``, and the router refuses a
    ``put`` on each key of ``publishers`` from any user not listed for it. A peer without valid
    credentials cannot connect at all.
    """

    model_config = ConfigDict(extra="forbid")

    enabled: bool = False
    credentials: Path | None = Field(default=None, description="'user:password' per line; relative: config folder")
    launcher_user: str = Field(default="launcher", description="the router's own identity in credentials")
    publishers: dict[str, list[str]] = Field(
        default_factory=dict, description="key (relative to the namespace, wildcards allowed) -> users allowed to put")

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


def access_control(security: SecuritySettings, namespace: str, users: dict[str, str]) -> dict[str, Any]:
    """Zenoh ACL: for each protected key, deny publishing from every known user not allowed on it."""
    rules, subjects, policies = [], [], []
    for n, (suffix, allowed) in enumerate(sorted(security.publishers.items())):
        others = sorted(set(users) - set(allowed) - {security.launcher_user})
        if not others:
            continue
        # "reply" too: a durable topic's history reaches late subscribers as replies from the
        # publisher's cache, which a put-only rule would let through
        rules.append({"id": f"deny-put-{n}", "permission": "deny", "flows": ["ingress"],
                      "messages": ["put", "delete", "reply", "declare_queryable"],
                      "key_exprs": sorted({f"{namespace}/{suffix}", f"{namespace}/{suffix}/**".replace("**/**", "**")})})
        subjects.append({"id": f"not-allowed-{n}", "usernames": others})
        policies.append({"rules": [f"deny-put-{n}"], "subjects": [f"not-allowed-{n}"]})
    return {"enabled": True, "default_permission": "allow", "rules": rules, "subjects": subjects, "policies": policies}


class AgentSpec(BaseModel):
    """One agent to run: a unique name, the class to import, its params."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field(pattern=r"^[A-Za-z0-9_\-]+$", description="unique; letters, digits, _ and -")
    cls: str = Field(alias="class", pattern=r"^[\w.]+:\w+$", description="import path package.module:Class")
    params: dict[str, Any] = Field(default_factory=dict)
    ends_run: bool = Field(default=False, description="the run ends once every such agent has finished")
    restart: bool = Field(default=True, description="restart this agent when it crashes")
    user: str | None = Field(default=None, description="its identity in security.credentials")


class LaunchSettings(BaseModel):
    model_config = ConfigDict(extra="forbid")

    processes: Literal["separate", "single"] = Field(
        default="separate", description="separate: one spawned OS process per agent; single: all in one"
    )
    restart: RestartPolicy = Field(default_factory=RestartPolicy)
    shutdown_timeout_s: float = Field(default=4.0, gt=0, le=30)
    max_run_s: float | None = Field(default=None, gt=0, description="fail the run if it takes longer")


class SystemConfig(BaseModel):
    """The whole system as a TOML file describes it."""

    model_config = ConfigDict(extra="forbid")

    namespace: str = Field(default="cil", pattern=r"^[A-Za-z0-9_\-]+(/[A-Za-z0-9_\-]+)*$")
    zenoh: ZenohSettings = Field(default_factory=ZenohSettings)
    rerun: RerunSettings = Field(default_factory=RerunSettings)
    launch: LaunchSettings = Field(default_factory=LaunchSettings)
    security: SecuritySettings = Field(default_factory=SecuritySettings)
    record: RecordSettings = Field(default_factory=RecordSettings)
    agents: list[AgentSpec] = Field(default_factory=list)

    @model_validator(mode="after")
    def _names_unique(self) -> "SystemConfig":
        names = [a.name for a in self.agents]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"agent names must be unique, repeated: {dupes}")
        return self


def import_class(path: str) -> type:
    """Import ``package.module:Class``; errors say which part was not found."""
    module_name, _, attr = path.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ConfigError(f"cannot import module {module_name!r} (from {path!r}): {exc}") from exc
    try:
        return getattr(module, attr)
    except AttributeError as exc:
        raise ConfigError(f"module {module_name!r} has no class {attr!r} (from {path!r})") from exc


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


def parse_config(data: dict[str, Any], source: str = "<config>") -> SystemConfig:
    """Validate a config mapping and every agent's params; raise ConfigError naming the field."""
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
    for index, spec in enumerate(cfg.agents):
        try:
            validate_agent_params(spec, source, index)
        except ConfigError as exc:
            if str(exc).startswith(source):
                raise
            raise ConfigError(f"{source}: agents[{index}] ({spec.name}).class: {exc}") from exc
    return cfg


def load_config(path: str | Path) -> SystemConfig:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config: {exc.strerror}") from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from exc
    credentials = data.get("security", {}).get("credentials") if isinstance(data.get("security"), dict) else None
    if isinstance(credentials, str) and not Path(credentials).is_absolute():
        data["security"]["credentials"] = str(path.resolve().parent / credentials)  # relative to the config
    return parse_config(data, str(path))


def build_zenoh_config(settings: ZenohSettings) -> zenoh.Config:
    """The one place a ``zenoh.Config`` is made from our settings."""
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(settings.mode))
    listen = settings.listen or (settings.peer_listen if settings.mode == "peer" else [])
    conf.insert_json5("listen/endpoints", json.dumps(listen))
    conf.insert_json5("connect/endpoints", json.dumps(settings.connect))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(settings.multicast_scouting))
    for key, value in settings.extra.items():
        conf.insert_json5(key, json.dumps(value))
    return conf
