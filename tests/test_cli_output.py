"""What a newcomer reads on the console: `cil status` says why it found nothing, `cil --help`
shows runnable examples, the launcher names every output of a run, library banners stay out."""

from __future__ import annotations

import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cil.runtime import rerun_sink
from cil.runtime.agent import open_session
from cil.runtime.config import ZenohSettings, credentials_extra, tls_extra
from cil.runtime.launcher import output_lines
from tests.conftest import free_port
from tests.support.processes import REPO, child_env, pid_alive, run_cil


def test_status_against_a_closed_port_says_it_could_not_connect(endpoint):
    for mode in ("peer", "client"):
        result = run_cil("status", "--connect", endpoint, "--mode", mode, "--timeout", "0.5")
        assert result.returncode == 1
        assert f"could not connect to {endpoint}" in result.stderr, result.stderr
        assert "no live agents" not in result.stdout + result.stderr


@pytest.mark.integration
def test_status_against_a_secured_system_says_authentication_was_refused(endpoint, tmp_path):
    credentials = tmp_path / "credentials.txt"
    credentials.write_text("launcher:l-secret\nobserver:o-secret\n")
    router = open_session(ZenohSettings(mode="router", listen=[endpoint],
                                        extra=credentials_extra("launcher", "l-secret", credentials)))
    try:
        anonymous = run_cil("status", "--connect", endpoint, "--timeout", "0.5")
        assert anonymous.returncode == 1
        assert "refused the session" in anonymous.stderr and "--user" in anonymous.stderr, anonymous.stderr
        wrong = subprocess.run([sys.executable, "-m", "cil.runtime.cli", "status", "--connect", endpoint, "--user",
                                "observer", "--timeout", "0.5"], cwd=REPO, capture_output=True, text=True,
                               env={**child_env(), "CIL_PASSWORD": "wrong"}, timeout=60)
        assert wrong.returncode == 1
        assert "authentication refused" in wrong.stderr, wrong.stderr
        right = subprocess.run([sys.executable, "-m", "cil.runtime.cli", "status", "--connect", endpoint, "--user",
                                "observer", "--timeout", "0.5"], cwd=REPO, capture_output=True, text=True,
                               env={**child_env(), "CIL_PASSWORD": "o-secret"}, timeout=60)
        assert "no live agents" in right.stdout, right.stdout + right.stderr
    finally:
        router.close()


def test_the_frameworks_help_describes_the_framework():
    """`cil --help` opens with the runtime; the paper's application describes itself in its own commands."""
    opening = run_cil("--help").stdout.split("positional arguments:")[0]
    assert "robot-agent runtime on Eclipse Zenoh" in opening, opening
    assert not any(word in opening.lower() for word in ("nao", "imitation", "concept", "paper")), opening
    assert "paper" in run_cil("experiment", "--help").stdout


def test_help_examples_are_commands_a_shell_can_run():
    result = run_cil("--help")
    assert result.returncode == 0
    lines = result.stdout.splitlines()
    attach = next(i for i, line in enumerate(lines) if "cil attach" in line)
    assert lines[attach].rstrip().endswith("\\"), lines[attach]  # continued, not one line with a gap
    assert "   --param" not in lines[attach]


def test_closing_lines_name_report_results_figures_and_recording(tmp_path):
    for name in ("report.md", "results.json", "fig4_scores.png", "fig5_protosymbols.png", "recording.rrd",
                 "body.clock", "memory-fold1.npz"):
        (tmp_path / name).write_text("x")
    lines = output_lines(tmp_path)
    assert [line.split()[0] for line in lines] == ["report:", "results:", "figure:", "figure:", "recording:"]
    assert f"{tmp_path / 'report.md'}" in lines[0] and f"rerun {tmp_path / 'recording.rrd'}" in lines[-1]


def test_record_demos_progress_is_plain_lines_in_a_log(tmp_path):
    result = run_cil("record-demos", "--per-action", "1", "--out", str(tmp_path / "demos.npz"), timeout=120)
    assert result.returncode == 0, result.stderr
    assert "\r" not in result.stderr + result.stdout
    assert "recording 9/9" in result.stderr.splitlines()
    assert result.stdout.startswith(f"wrote {tmp_path / 'demos.npz'}: 9 demonstrations")


def test_keys_prints_readable_types_and_angle_placeholders():
    result = run_cil("keys")
    assert result.returncode == 0
    assert "StringConstraints" not in result.stdout and "{agent}" not in result.stdout
    assert "`effect`: str matching ^[a-z][a-z0-9_-]{0,31}$ | None" in result.stdout
    assert "`<ns>/agents/<agent>`" in result.stdout


def listening_addresses(port: int) -> set[str]:
    """IPv4 addresses with a socket listening on ``port`` (from /proc/net/tcp)."""
    out = set()
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        local, state = line.split()[1], line.split()[3]
        address, _, hex_port = local.partition(":")
        if state == "0A" and int(hex_port, 16) == port:
            out.add(socket.inet_ntoa(bytes.fromhex(address)[::-1]))
    return out


def test_rerun_server_listens_on_loopback_and_stops_with_the_run():
    port = free_port()
    server, url = rerun_sink.start_server(port)
    try:
        assert url == f"rerun+http://127.0.0.1:{port}/proxy"
        assert listening_addresses(port) == {"127.0.0.1"}
    finally:
        rerun_sink.stop_server(server)
    assert server.poll() is not None and not listening_addresses(port)


def test_rerun_server_dies_with_a_killed_launcher(tmp_path):
    port = free_port()
    script = ("import sys, time; from cil.runtime import rerun_sink; "
              "s, _ = rerun_sink.start_server(int(sys.argv[1])); print(s.pid, flush=True); time.sleep(60)")
    parent = subprocess.Popen([sys.executable, "-c", script, str(port)], stdout=subprocess.PIPE, text=True)
    server_pid = int(parent.stdout.readline())
    assert listening_addresses(port) == {"127.0.0.1"}
    parent.kill()
    parent.wait(5)
    deadline = time.monotonic() + 10
    while pid_alive(server_pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not pid_alive(server_pid)


def test_a_log_line_names_its_level_once_and_keeps_its_traceback():
    """Each line is ``date time logger LEVEL message`` (it read ``WARNING WARNING:logger:message``)."""
    script = ("import logging; from cil.runtime import logs; logs.configure(logging.INFO); "
              "log = logging.getLogger('cil.agent.teacher2'); log.warning('%s: waiting for the arm', 't2-x')\n"
              "try:\n    1 / 0\nexcept ZeroDivisionError:\n    log.exception('lesson failed')")
    result = subprocess.run([sys.executable, "-c", script], cwd=REPO, env=child_env(), capture_output=True, text=True,
                            timeout=60)
    lines = result.stderr.splitlines()
    assert [line.split(" ", 2)[2] for line in lines[:2]] == ["cil.agent.teacher2 WARNING t2-x: waiting for the arm",
                                                              "cil.agent.teacher2 ERROR lesson failed"], result.stderr
    assert lines[2] == "Traceback (most recent call last):" and lines[-1] == "ZeroDivisionError: division by zero"


def test_without_the_packaged_viewer_binary_the_server_runs_the_rerun_script(monkeypatch):
    """The fallback of ``_rerun_binary``: with no ``rerun_cli`` package to import, the ``rerun``
    executable beside the interpreter (or on PATH) is used."""
    monkeypatch.setitem(sys.modules, "rerun_cli", None)  # `import rerun_cli` raises ImportError
    script = rerun_sink.rerun_cli()
    assert script is not None and Path(script).exists()
    assert rerun_sink._rerun_binary() == script


def test_import_quietly_drops_the_banner_and_keeps_other_output(tmp_path, monkeypatch, capfd):
    (tmp_path / "noisy_ext.py").write_text(
        "import os\nos.write(2, b'noisy build time: today\\n')\nos.write(1, b'real output\\n')\nVALUE = 7\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    from cil.sim.quiet_import import import_quietly

    module = import_quietly("noisy_ext", r"noisy build time:")
    out, err = capfd.readouterr()
    assert module.VALUE == 7
    assert out == "real output\n" and "noisy" not in err


@pytest.fixture(scope="module")
def tls_routers(tmp_path_factory):
    """Routers on free ports: TLS, mutual TLS (both with user/password), plain tcp; the CA that signed
    theirs, a client certificate from it and one from another CA."""
    from tests.support.certs import Authority

    tmp = tmp_path_factory.mktemp("pki")
    ca, rogue = Authority(tmp / "ca"), Authority(tmp / "rogue", "rogue CA")
    router, client, stranger = ca.issue("router"), ca.issue("client"), rogue.issue("client")
    credentials = tmp / "credentials.txt"
    credentials.write_text("launcher:l-secret\nops:o-secret\n")
    login = credentials_extra("launcher", "l-secret", credentials)
    ports = {"tls": free_port(), "mtls": free_port(), "tcp": free_port()}
    sessions = [
        open_session(ZenohSettings(mode="router", listen=[f"tls/127.0.0.1:{ports['tls']}"], extra={
            **login, **tls_extra(ca.ca, router.cert, router.key, listen=True)})),
        open_session(ZenohSettings(mode="router", listen=[f"tls/127.0.0.1:{ports['mtls']}"], extra={
            **login, **tls_extra(ca.ca, router.cert, router.key, listen=True, mutual=True)})),
        open_session(ZenohSettings(mode="router", listen=[f"tcp/127.0.0.1:{ports['tcp']}"])),
    ]
    try:
        yield ports, {"ca": ca.ca, "rogue": rogue.ca, "cert": client.cert, "key": client.key,
                      "stranger": stranger.cert, "stranger-key": stranger.key}
    finally:
        for session in sessions:
            session.close()


#: (what is wrong, the router, the endpoint's protocol, the flags, what the message must say)
TLS_CASES = [
    ("no --tls-ca", "tls", "tls", [], r"is TLS: pass --tls-ca PEM, the CA that signed the router's certificate"),
    ("plain tcp to a TLS port", "tls", "tcp", [],
     r"tcp/127\.0\.0\.1:\d+ is a TLS port: connect to tls/127\.0\.0\.1:\d+ and pass --tls-ca PEM"),
    ("another CA", "tls", "tls", ["--tls-ca", "rogue"],
     r"the router's certificate does not verify against --tls-ca .*rogue.*: pass the CA that signed it"),
    ("no client certificate", "mtls", "tls", ["--tls-ca", "ca"],
     r"the router asks for a client certificate \(mutual TLS\): pass --tls-cert PEM and --tls-key PEM"),
    ("a client certificate another CA signed", "mtls", "tls",
     ["--tls-ca", "ca", "--tls-cert", "stranger", "--tls-key", "stranger-key"],
     r"the router refused the client certificate --tls-cert .*client\.pem: it is not signed by the CA the router"),
    ("TLS to a plain port", "tcp", "tls", [], r"does not speak TLS: it is a plain Zenoh port, connect to tcp/"),
    ("TLS holds, the password is wrong", "mtls", "tls", ["--tls-ca", "ca", "--tls-cert", "cert", "--tls-key", "key"],
     r"authentication refused by tls/127\.0\.0\.1:\d+: check --user and the password in CIL_PASSWORD"),
]


@pytest.mark.integration
@pytest.mark.parametrize("what, router, proto, flags, expected", TLS_CASES, ids=[c[0] for c in TLS_CASES])
def test_a_tls_failure_says_what_is_wrong_and_the_fix(tls_routers, what, router, proto, flags, expected):
    ports, files = tls_routers
    endpoint = f"{proto}/127.0.0.1:{ports[router]}"
    given = [str(files[f]) if i % 2 else f for i, f in enumerate(flags)]
    began = time.monotonic()
    result = subprocess.run([sys.executable, "-m", "cil.runtime.cli", "status", "--connect", endpoint, "--mode",
                             "client", "--user", "ops", *given, "--timeout", "0.5"], cwd=REPO, capture_output=True,
                            text=True, env={**child_env(), "CIL_PASSWORD": "wrong"}, timeout=60)
    took_s = time.monotonic() - began
    assert result.returncode == 1, result.stdout + result.stderr
    assert re.search(expected, result.stderr), result.stderr
    # a client gives up after the tool's 2 s link timeout and the 1-1.5 s probe for the reason, not
    # after Zenoh's own 10 s (a TLS hello to a plain port took 11-12 s before): 3-4 s here
    assert took_s < 8.0, f"{what}: {took_s:.1f} s"
    if "password" not in what:
        assert "authentication refused" not in result.stderr and "check the password" not in result.stderr


@pytest.mark.parametrize("argv", [["keys"], ["launch", "--list"]])
def test_output_into_a_closed_pipe_ends_quietly(argv):
    """`cil keys | head`: once the reader has gone the command stops, with no traceback."""
    proc = subprocess.Popen([sys.executable, "-m", "cil.runtime.cli", *argv], cwd=REPO, env=child_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    proc.stdout.close()  # before the command writes its first line
    err = proc.stderr.read()
    assert proc.wait(60) == 141, err
    assert err == ""


def test_a_log_line_says_its_level_once():
    script = ("import logging; from cil.runtime import logs; logs.configure(logging.INFO); "
              "logging.getLogger('cil.agent.teacher2').warning('t2-1: %s; performing it again', 'late')")
    result = subprocess.run([sys.executable, "-c", script], cwd=REPO, env=child_env(), capture_output=True, text=True,
                            timeout=60)
    assert re.fullmatch(r"\S+ \S+ cil\.agent\.teacher2 WARNING t2-1: late; performing it again\n", result.stderr), \
        result.stderr


def test_launch_listen_is_checked_like_the_config_and_a_port_in_use_is_named(tmp_path):
    config = tmp_path / "one.toml"
    config.write_text('namespace = "one"\n[rerun]\nsink = "off"\n[[agents]]\nname = "echo"\n'
                      'class = "tests.support.agents:EchoAgent"\n')
    no_protocol = run_cil("launch", str(config), "--out", str(tmp_path / "a"), "--listen", "127.0.0.1:7447")
    assert no_protocol.returncode == 2
    assert "zenoh.listen: Value error, endpoint '127.0.0.1:7447' needs a protocol" in no_protocol.stderr
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        endpoint = f"tcp/127.0.0.1:{taken.getsockname()[1]}"
        in_use = run_cil("launch", str(config), "--out", str(tmp_path / "b"), "--listen", endpoint)
    assert in_use.returncode == 2, in_use.stdout + in_use.stderr
    assert in_use.stderr == (f"cil launch: cannot listen on {endpoint}: Address already in use (another system on "
                             "that port? `cil launch --listen tcp/127.0.0.1:0` picks a free one)\n")
