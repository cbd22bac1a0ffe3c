"""A Dask scheduler's address: parsed before any work, and probed within a stated time.

``--scheduler ADDRESS`` names a ``distributed`` scheduler.  :func:`scheduler_address`
reads it as ``[tcp://]HOST:PORT`` (HOST an IPv4 address, an IPv6 address in brackets or a
host name; 1 <= PORT <= 65535) and refuses anything else at once, naming what is wrong:
another scheme (``tls://`` needs certificates the command line cannot pass, ``ucx://`` the
UCX extra, ``inproc://`` exists only inside one process), an empty text, a bad host or port.

:func:`probe_scheduler` then asks the address who it is (Dask's own ``identity`` call) in a
thread of its own, and gives up after :data:`CONNECT_SECONDS`: a closed port, a host that
does not answer, or a server that is not a Dask scheduler is one :class:`PsrVerifyError`
instead of a ``distributed.Client`` that retries, times out on its own clock and prints
"Exception ignored in Client.__del__" when it is collected.

>>> scheduler_address("tcp://[::1]:8786")
'tcp://[::1]:8786'
>>> scheduler_address("127.0.0.1:8786")
'tcp://127.0.0.1:8786'
"""

from __future__ import annotations

import ipaddress
import re
import socket
import threading
import time
from typing import Any

from psrverify.errors import PsrVerifyError

__all__ = ["CONNECT_SECONDS", "SCHEMES", "API_SCHEMES", "scheduler_address", "probe_scheduler"]

#: How long (seconds) to wait for a Dask scheduler to answer before refusing the address.
CONNECT_SECONDS = 10.0
#: The schemes the command line connects over (the others are refused by name).
SCHEMES = ("tcp",)
#: The schemes :class:`~psrverify.executor.DaskExecutor` takes: also this process's ``inproc://``.
API_SCHEMES = ("tcp", "inproc")
#: Why another scheme is refused.
_UNSUPPORTED = {
    "tls": "it needs certificates the command line cannot pass",
    "wss": "it needs certificates the command line cannot pass",
    "ws": "psrverify connects over tcp:// only",
    "ucx": "it needs the UCX extra (ucx-py) on every machine",
    "inproc": "such an address exists only inside the process that made it",
}
#: Host names: dot-separated labels of letters, digits, '-' (not at either end) and '_' (Docker's service names).
_HOSTNAME = re.compile(r"(?!-)[A-Za-z0-9_-]{1,63}(?<!-)(?:\.(?!-)[A-Za-z0-9_-]{1,63}(?<!-))*\.?")
_EXPECTED = "expected tcp://HOST:PORT, such as tcp://10.0.0.5:8786 or tcp://[::1]:8786 (what 'dask scheduler' prints)"


def _refuse(text: str, why: str) -> PsrVerifyError:
    return PsrVerifyError(f"{text!r} is not a scheduler address: {why}; {_EXPECTED}", where="--scheduler")


def _host(text: str, host: str) -> str:
    """The host as it goes into the address (an IPv6 address in brackets)."""
    if host.startswith("["):
        if not host.endswith("]"):
            raise _refuse(text, "its IPv6 address has no closing ']' before the port")
        try:
            return f"[{ipaddress.IPv6Address(host[1:-1])}]"
        except ValueError:
            raise _refuse(text, f"{host} is not an IPv6 address in brackets") from None
    if ":" in host:
        raise _refuse(text, "an IPv6 address goes in brackets, as tcp://[::1]:8786")
    if re.fullmatch(r"[0-9.]+", host):
        try:
            return str(ipaddress.IPv4Address(host))
        except ValueError:
            raise _refuse(text, f"{host} is not an IPv4 address") from None
    if len(host) > 253 or not _HOSTNAME.fullmatch(host):
        raise _refuse(text, f"{host!r} is not a host name")
    return host


def scheduler_address(text: str, *, schemes: tuple[str, ...] = SCHEMES) -> str:
    """``text`` as the ``tcp://HOST:PORT`` address of a Dask scheduler (no scheme means
    ``tcp://``), or a :class:`PsrVerifyError` at ``--scheduler`` saying what is wrong.

    ``schemes`` may add ``"inproc"`` (the API's: a ``LocalCluster(processes=False)`` of this
    process), kept as given."""
    if not isinstance(text, str) or not text.strip():
        raise _refuse(str(text), "it is empty")
    address = text.strip()
    scheme, sep, rest = address.partition("://")
    if not sep:
        scheme, rest = "tcp", address
    scheme = scheme.lower()
    if scheme == "inproc" and scheme in schemes and rest:
        return address
    if scheme not in schemes or scheme != "tcp":
        why = _UNSUPPORTED.get(scheme, "psrverify connects over tcp:// only")
        raise PsrVerifyError(f"the scheme {scheme}:// of {text!r} is not supported ({why}); {_EXPECTED}",
                             where="--scheduler")
    host, colon, port = rest.rpartition(":")
    if not colon or not host:
        raise _refuse(text, "it has no HOST:PORT")
    if not re.fullmatch(r"[0-9]{1,5}", port) or not 1 <= int(port) <= 65535:
        raise _refuse(text, f"the port {port!r} is not a number from 1 to 65535")
    return f"tcp://{_host(text, host)}:{int(port)}"


async def _identity(address: str, seconds: float) -> dict[str, Any]:  # asyncio: imported by the caller
    from distributed.comm import connect
    from distributed.core import send_recv

    try:
        comm = await connect(address, timeout=seconds)  # with Dask's handshake
    except (OSError, TimeoutError):
        raise
    except Exception as err:  # noqa: BLE001 - whatever a stranger's port sends back
        raise _NotDask(_one_line(err)) from None
    try:
        reply = await send_recv(comm, op="identity", reply=True)
    except Exception as err:  # noqa: BLE001 - the same
        raise _NotDask(_one_line(err)) from None
    finally:
        comm.abort()
    return reply if isinstance(reply, dict) else {}


def _one_line(err: BaseException) -> str:
    return " ".join(f"{type(err).__name__}: {err}".split())[:120]


class _NotDask(Exception):
    """Something answered at the address, but not in Dask's protocol."""


def _reach(address: str, seconds: float) -> None:
    """A plain TCP connection first: an unknown host or a closed port is refused at once (Dask's
    own connect retries a refused port until its deadline)."""
    host, _, port = address[len("tcp://"):].rpartition(":")
    socket.getaddrinfo(host.strip("[]"), int(port), type=socket.SOCK_STREAM)
    with socket.create_connection((host.strip("[]"), int(port)), timeout=seconds):
        pass


def probe_scheduler(address: str, seconds: float = CONNECT_SECONDS) -> None:
    """Refuse ``address`` (a :func:`scheduler_address`) with one :class:`PsrVerifyError` unless a
    Dask scheduler answers there within ``seconds``."""
    import asyncio  # only when a scheduler is used: the command line stays quick to start

    outcome: dict[str, Any] = {}
    deadline = time.monotonic() + seconds

    def ask() -> None:
        try:
            _reach(address, seconds)
            left = max(0.5, deadline - time.monotonic())
            outcome["reply"] = asyncio.run(asyncio.wait_for(_identity(address, left), left))
        except socket.gaierror as err:
            outcome["error"] = f"its host name is not known ({err.strerror})"
        except ConnectionRefusedError:
            outcome["error"] = "the connection was refused (nothing listens on that port)"
        except (asyncio.TimeoutError, TimeoutError):  # socket.timeout is TimeoutError too
            outcome["error"] = f"no answer within {seconds:g} s"
        except OSError as err:
            outcome["error"] = f"cannot connect ({err.strerror or err})"
        except _NotDask as err:
            outcome["error"] = f"what answered there is not a Dask scheduler ({err})"
        except Exception as err:  # noqa: BLE001 - a refused or failed connection, whatever its type
            outcome["error"] = _one_line(err)

    thread = threading.Thread(target=ask, name="psrverify-scheduler-probe", daemon=True)
    thread.start()
    thread.join(seconds + 2.0)
    if thread.is_alive():
        outcome.setdefault("error", f"no answer within {seconds:g} s")
    error = outcome.get("error")
    if error is None and outcome.get("reply", {}).get("type") != "Scheduler":
        error = "what answered there is not a Dask scheduler"
    if error is not None:
        raise PsrVerifyError(f"cannot reach a Dask scheduler at {address}: {error}; "
                             "start one with 'dask scheduler' and pass the address it prints", where="--scheduler")
