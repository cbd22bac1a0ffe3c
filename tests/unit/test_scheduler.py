"""Dask scheduler addresses: what ``--scheduler`` takes, what it refuses and why, and the probe's deadline."""

import socket
import time

import pytest

from psrverify.errors import PsrVerifyError
from psrverify.scheduler import API_SCHEMES, probe_scheduler, scheduler_address


@pytest.mark.parametrize(
    ("text", "address"),
    [
        ("tcp://127.0.0.1:8786", "tcp://127.0.0.1:8786"),
        ("127.0.0.1:8786", "tcp://127.0.0.1:8786"),  # no scheme: tcp, as distributed reads it
        ("TCP://10.0.0.5:1", "tcp://10.0.0.5:1"),
        ("  tcp://localhost:65535 ", "tcp://localhost:65535"),
        ("tcp://[::1]:8786", "tcp://[::1]:8786"),
        ("tcp://[2001:DB8:0:0:0:0:0:1]:8786", "tcp://[2001:db8::1]:8786"),  # written as Python writes it
        ("tcp://node-7.cluster.example.org:8786", "tcp://node-7.cluster.example.org:8786"),
        ("dask_scheduler:8786", "tcp://dask_scheduler:8786"),  # a Docker service name
        ("tcp://127.0.0.1:08786", "tcp://127.0.0.1:8786"),
    ],
)
def test_addresses_that_are_taken(text, address):
    assert scheduler_address(text) == address


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("", "is empty"),
        ("tls://127.0.0.1:8786", "the scheme tls:// of 'tls://127.0.0.1:8786' is not supported (it needs certificates"),
        ("ucx://127.0.0.1:8786", "the scheme ucx:// "),
        ("ws://127.0.0.1:8786", "the scheme ws:// "),
        ("inproc://10.0.0.1/5/1", "the scheme inproc:// "),
        ("http://127.0.0.1:8786", "the scheme http:// "),
        ("tcp://127.0.0.1", "has no HOST:PORT"),
        ("tcp://:8786", "has no HOST:PORT"),
        ("tcp://127.0.0.1:0", "the port '0' is not a number from 1 to 65535"),
        ("tcp://127.0.0.1:65536", "the port '65536'"),
        ("tcp://127.0.0.1:86x", "the port '86x'"),
        ("tcp://127.0.0.1:8786/", "the port '8786/'"),
        ("tcp://[::1:8786", "no closing ']'"),
        ("tcp://[::g]:8786", "[::g] is not an IPv6 address in brackets"),
        ("tcp://::1:8786", "an IPv6 address goes in brackets"),
        ("tcp://256.0.0.1:8786", "256.0.0.1 is not an IPv4 address"),
        ("tcp://1.2.3:8786", "1.2.3 is not an IPv4 address"),
        ("tcp://-bad-.example:8786", "'-bad-.example' is not a host name"),
        ("tcp://a..b:8786", "'a..b' is not a host name"),
    ],
)
def test_addresses_that_are_refused_say_why(text, needle):
    with pytest.raises(PsrVerifyError) as info:
        scheduler_address(text)
    assert info.value.where == "--scheduler"
    assert needle in info.value.what and "expected tcp://HOST:PORT" in info.value.what
    assert "\n" not in str(info.value)


def test_the_api_also_takes_this_processs_inproc_address():
    assert scheduler_address("inproc://10.0.0.1/5/1", schemes=API_SCHEMES) == "inproc://10.0.0.1/5/1"
    with pytest.raises(PsrVerifyError, match="tls://"):
        scheduler_address("tls://10.0.0.1:1", schemes=API_SCHEMES)


def test_a_silent_port_is_refused_at_the_deadline():
    """A listener that accepts and never answers: the probe gives up at its deadline, not later."""
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen()
        port = server.getsockname()[1]
        start = time.monotonic()
        with pytest.raises(PsrVerifyError, match=r"no answer within 1 s") as info:
            probe_scheduler(f"tcp://127.0.0.1:{port}", 1.0)
        assert time.monotonic() - start < 4.0
    assert f"cannot reach a Dask scheduler at tcp://127.0.0.1:{port}" in info.value.what


def test_an_unknown_host_is_refused_at_once():
    start = time.monotonic()
    with pytest.raises(PsrVerifyError, match="host name is not known"):
        probe_scheduler("tcp://no-such-host.invalid:8786", 5.0)
    assert time.monotonic() - start < 5.0


def test_a_live_scheduler_answers_the_probe():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=None,
                                  scheduler_kwargs={"protocol": "tcp", "host": "127.0.0.1", "dashboard": False}) as cluster:
        probe_scheduler(cluster.scheduler_address, 10.0)  # no error
