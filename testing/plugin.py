"""cil's pytest plugin: fixtures for testing agents over real Zenoh, registered by entry point
(``[project.entry-points.pytest11] cil = "cil.testing.plugin"``), so installing cil is enough.

A suite that uses none of its fixtures sees no change: nothing here is autouse, no option or
asyncio mode is set, no marker is needed, and nothing of cil (or Zenoh) is imported until a
fixture is used. The async fixtures are pytest-asyncio's and work in its strict mode as in auto
mode; agents run on the loop of the test that uses them (function scope, pytest-asyncio's
default). ``-p no:cil`` turns the plugin off.

Fixtures (each named ``cil_*`` so that none clashes with a suite's own):

- ``cil_endpoint``: ``tcp/127.0.0.1:<free port>``, for a system the test launches itself.
- ``cil_router``: a Zenoh router listening there (multicast scouting off), namespace ``test``.
- ``cil_client``: the test's own node on it (``cil.testing.Client``): ``publish``, ``subscribe``
  (an ``Inbox`` to ``await inbox.next()``), ``call``, ``wait_up``, ``info``.
- ``cil_agents``: ``await cil_agents.start(MyAgent, "mine")`` serves an agent on the test's loop and
  returns it once up; ``await cil_agents.spawn(MyAgent, "mine")`` runs it in a process of its own.
- ``cil_lag``: this test's loop-lag record; ``cil_agents`` adds its agents' figures to it when the
  test ends, and the run ends with a section listing every test's (p99 per agent).
"""

from __future__ import annotations

from collections.abc import AsyncIterator, Iterator
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from cil.testing.agents import Agents
    from cil.testing.lag import LagRecord
    from cil.testing.network import Client, Router

try:
    import pytest_asyncio
except ImportError:  # the async fixtures then say what to install
    pytest_asyncio = None

#: the user property a test's lag figures travel under on its teardown report (so that they reach
#: the run's summary from pytest-xdist's workers too)
_PROPERTY = "cil_lag"


@pytest.fixture
def cil_endpoint() -> str:
    """A free loopback endpoint (``tcp/127.0.0.1:<port>``): where ``cil_router`` listens, or where a
    system the test launches (``cil launch`` with ``[zenoh] listen = [endpoint]``) may."""
    from cil.testing.network import free_endpoint

    return free_endpoint()


@pytest.fixture
def cil_router(cil_endpoint: str) -> Iterator[Router]:
    """A Zenoh router on ``cil_endpoint`` for this test's agents and client (namespace ``test``),
    closed after them."""
    from cil.testing.network import Router

    router = Router(cil_endpoint)
    try:
        yield router
    finally:
        router.close()


@pytest.fixture
def cil_lag(request: pytest.FixtureRequest) -> Iterator[LagRecord]:
    """This test's record of its agents' event-loop lag: ``cil_lag.add(figures)`` for agents the
    kit did not start (``cil.testing.LagWatch`` on a launched system); listed at the end of the run."""
    from cil.testing.lag import LagRecord

    record = LagRecord(request.node.nodeid)
    yield record
    if record.figures:
        request.node.user_properties.append(
            (_PROPERTY, {label: figures.model_dump() for label, figures in record.figures.items()}))


if pytest_asyncio is not None:

    @pytest_asyncio.fixture
    async def cil_client(cil_router: Router) -> AsyncIterator[Client]:
        """The test's own node on ``cil_router``'s network, in its namespace: publish, subscribe,
        call, wait for agents, read their info."""
        from cil.testing.network import Client

        client = Client(cil_router.settings(), cil_router.namespace)
        try:
            yield client
        finally:
            await client.close()

    @pytest_asyncio.fixture
    async def cil_agents(cil_router: Router, cil_client: Client, cil_lag: LagRecord,
                         tmp_path) -> AsyncIterator[Agents]:
        """Agents on ``cil_router``, on the test's loop (``start``) or in processes (``spawn``),
        their files in ``tmp_path``; stopped when the test ends, after their lag is recorded."""
        from cil.testing.agents import Agents

        async with Agents(cil_router, cil_client, tmp_path) as agents:
            try:
                yield agents
            finally:
                cil_lag.add(await agents.lag())

else:

    def _needs_pytest_asyncio(name: str):
        def fixture() -> None:
            raise pytest.UsageError(f"{name} is an async fixture: install pytest-asyncio "
                                   "(pip install 'conceptual-imitation[testing]')")

        return pytest.fixture(name=name)(fixture)

    cil_client = _needs_pytest_asyncio("cil_client")
    cil_agents = _needs_pytest_asyncio("cil_agents")


class _LagSummary:
    """Collects each test's lag figures from its teardown report, in this process or from a worker."""

    def __init__(self) -> None:
        self.records: list[tuple[str, dict[str, dict]]] = []

    def pytest_runtest_logreport(self, report: pytest.TestReport) -> None:
        if report.when == "teardown":
            self.records += [(report.nodeid, value) for name, value in report.user_properties if name == _PROPERTY]


def pytest_configure(config: pytest.Config) -> None:
    config.pluginmanager.register(_LagSummary(), _PROPERTY)


def pytest_terminal_summary(terminalreporter, exitstatus: int, config: pytest.Config) -> None:
    """List each test's agents' loop lag (p99), worst first, when any test recorded some."""
    summary = config.pluginmanager.get_plugin(_PROPERTY)
    if summary is None or not summary.records:
        return
    from cil.runtime.schemas import LoopLag
    from cil.testing.lag import lag_lines

    records = [(test, {label: LoopLag.model_validate(f) for label, f in figures.items()})
               for test, figures in summary.records]

    def worst(record: tuple[str, dict[str, LoopLag]]) -> float:
        return max(f.p99_ms for f in record[1].values())

    terminalreporter.section("cil: event-loop lag of each test's agents (p99 ms)")
    for test, figures in sorted(records, key=worst, reverse=True):
        agents = ", ".join(f"{label} {f.p99_ms:.1f}" if f.samples else f"{label} -"
                           for label, f in sorted(figures.items()))
        terminalreporter.write_line(f"{test}: {agents}")
        if config.getoption("verbose") > 0:
            for line in lag_lines(figures):
                terminalreporter.write_line(f"    {line}")
