"""The Dask cluster a build may run on: its client, and the check that refuses to send
work in the clear to a scheduler off this machine."""

from __future__ import annotations

from collections.abc import Callable

from ..core.errors import DatasetError


LOOPBACK = ("127.", "localhost", "[::1]", "::1")


def insecure_scheduler(address: str) -> str | None:
    """Why ``address`` is unsafe to send work to (a ``tcp://`` scheduler off this machine), or None.

    A Dask scheduler reached over plain TCP runs whatever any client that reaches its port
    sends it, on every worker; ``tls://`` with certificates (mutual TLS) admits only holders
    of a certificate of the cluster's CA."""
    if not address.startswith("tcp://"):
        return None
    host = address[len("tcp://"):]
    if host.startswith(LOOPBACK):
        return None
    return (f"{address} is plain TCP: the scheduler and its workers run whatever code any client that "
            f"reaches the port sends, and the meshes and shards travel unencrypted. Use tls:// with "
            f"certificates (docs/scale-out.md).")


def dask_client(address: str, log: Callable[[str], None] = lambda _: None):
    try:
        from distributed import Client
    except ImportError:
        raise DatasetError("the dask backend needs dask.distributed: pip install 'more-data[dask]'") from None
    why = insecure_scheduler(address)
    if why:
        import warnings

        warnings.warn(why, stacklevel=3)
        log(f"warning: {why}")
    try:
        return Client(address, timeout="10s")
    except OSError as e:
        raise DatasetError(f"cannot reach the Dask scheduler at {address}: {e}") from None
    except (TypeError, ValueError) as e:   # e.g. tls:// without certificates configured
        raise DatasetError(f"cannot connect to the Dask scheduler at {address}: {e} (a tls:// scheduler needs "
                           f"the distributed.comm.tls settings: docs/scale-out.md)") from None
