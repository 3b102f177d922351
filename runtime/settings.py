"""The settings an agent process needs before it knows its system: how its Zenoh session connects
and where its Rerun data goes, and the one place a ``zenoh.Config`` is built from them.

Apart from ``runtime.config`` (a whole system's TOML, which validates agent classes) so that the
agent base and the Rerun sink depend on these alone: the config imports the agent base, never the
other way round.
"""

from __future__ import annotations

import json
from typing import Any, Literal

import zenoh
from pydantic import BaseModel, ConfigDict, Field, field_validator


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
    lossless_wait_s: float = Field(
        default=30.0, gt=0,
        description="how long a lossless (BLOCK) put waits for a subscriber that stopped reading before Zenoh "
        "closes that subscriber's link, losing what was queued for it. Zenoh's own default is 5 s; the wait "
        "happens on the bus's writer thread, never on an agent's event loop",
    )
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


def build_zenoh_config(settings: ZenohSettings) -> zenoh.Config:
    """The one place a ``zenoh.Config`` is made from our settings."""
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(settings.mode))
    listen = settings.listen or (settings.peer_listen if settings.mode == "peer" else [])
    conf.insert_json5("listen/endpoints", json.dumps(listen))
    conf.insert_json5("connect/endpoints", json.dumps(settings.connect))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(settings.multicast_scouting))
    conf.insert_json5("transport/link/tx/queue/congestion_control/block/wait_before_close",
                      json.dumps(round(settings.lossless_wait_s * 1e6)))
    for key, value in settings.extra.items():
        conf.insert_json5(key, json.dumps(value))
    return conf
