"""Connecting to a Dask scheduler, for the studies that run on a cluster (sweep, tune,
the machining benchmark): the address checked first, a probe and a handshake that each
take at most a timeout, and a first worker waited for."""

from __future__ import annotations

import threading
from typing import Any

from edmsim.errors import ParameterError

__all__ = ["check_address", "connect_scheduler"]


def check_address(scheduler: Any) -> str:
    """A scheduler address ``tcp://HOST:PORT`` (or another Dask protocol), checked before
    any connection is tried, so that a malformed one fails at once."""
    if not isinstance(scheduler, str):
        raise ParameterError(f"scheduler = {scheduler!r} has the wrong type: expected an address such as 'tcp://127.0.0.1:8786'.")
    try:
        from distributed.comm.addressing import parse_address, parse_host_port

        protocol, location = parse_address(scheduler, strict=False)
        if protocol in ("tcp", "tls", "ucx", "ws", "wss"):
            host, port = parse_host_port(location)
            if not host or not 0 < int(port) < 65536:
                raise ValueError("no host or no port in 1-65535")
    except (ValueError, TypeError) as err:
        raise ParameterError(
            f"scheduler = {scheduler!r} is not a Dask scheduler address ({err}): give one such as 'tcp://127.0.0.1:8786'."
        ) from None
    return scheduler


def _probe_scheduler(scheduler: str, timeout: float) -> None:
    """Connect to ``scheduler`` and ask who it is, every step bounded by ``timeout`` seconds
    (Dask's own client start has no bound on a listener that accepts and never answers)."""
    import asyncio

    from distributed.comm.core import connect

    async def identity() -> Any:
        comm = await asyncio.wait_for(connect(scheduler, timeout=timeout), timeout)
        try:
            await asyncio.wait_for(comm.write({"op": "identity", "reply": True}), timeout)
            return await asyncio.wait_for(comm.read(), timeout)
        finally:
            comm.abort()

    outcome: list[Any] = []

    def run() -> None:  # a thread of its own: the caller may already run an event loop
        try:
            outcome.append(asyncio.run(identity()))
        except BaseException as err:  # reported below
            outcome.append(err)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(3 * timeout + 5)
    reply = outcome[0] if outcome else TimeoutError("no answer")
    if isinstance(reply, BaseException):
        reason = str(reply).splitlines()[0] if str(reply) else type(reply).__name__
        if isinstance(reply, (asyncio.TimeoutError, TimeoutError)):
            reason = f"no answer within {timeout:g} s"
        raise ParameterError(
            f"scheduler = {scheduler!r}: cannot connect to a Dask scheduler there within {timeout:g} s "
            f"({reason[:200]}); check the address and that the scheduler runs, or raise --connect-timeout."
        )
    if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
        raise ParameterError(
            f"scheduler = {scheduler!r}: what answers there is not a Dask scheduler; check the address."
        )


def connect_scheduler(scheduler: str, connect_timeout: float = 10.0) -> Any:
    """A ``distributed.Client`` of the Dask scheduler at ``scheduler`` with at least one
    worker; connecting (handshake included) and waiting for that worker each take at most
    ``connect_timeout`` seconds, and any failure is one :class:`ParameterError` sentence.
    Sweeps, tune and the machining benchmark connect through it."""
    import dask
    from distributed import Client

    _probe_scheduler(scheduler, connect_timeout)
    try:
        with dask.config.set({"distributed.comm.timeouts.connect": f"{connect_timeout}s"}):
            client = Client(scheduler, set_as_default=False, timeout=connect_timeout)
    except Exception as err:  # OSError, TimeoutError, or a protocol error from a listener that is not Dask
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ParameterError(
            f"scheduler = {scheduler!r}: cannot connect to a Dask scheduler there within {connect_timeout:g} s "
            f"({reason[:200]}); check the address and that the scheduler runs (sweep: or raise --connect-timeout)."
        ) from None
    try:
        client.wait_for_workers(1, timeout=connect_timeout)
    except (TimeoutError, OSError):
        client.close(timeout=connect_timeout)
        raise ParameterError(
            f"scheduler = {scheduler!r} has no workers (none joined within {connect_timeout:g} s): start some "
            f"with `dask worker {scheduler} --nthreads 1` (sweep: or raise --connect-timeout)."
        ) from None
    return client
