"""Ray on 127.0.0.1 only: a local instance or a cluster of nodes on this machine that listens on
no other interface (environment.md, "The alpha_d study on Ray").

Ray 2.58 never keeps a loopback node address: ``ray.init(_node_ip_address="127.0.0.1")`` and
``ray start --node-ip-address=127.0.0.1`` both replace it by the machine's own IP
(``ray._private.services.resolve_ip_for_localhost``), and its gRPC servers (GCS, raylet, the
workers) then listen on every interface. :func:`bind_to_loopback` keeps the loopback address, so
that every server Ray starts from this process binds 127.0.0.1 (``tests/test_study.py`` reads the
listening sockets). A cluster across machines is started with Ray's own ``ray start`` instead, on
a trusted network only (Ray's advice: a Ray cluster runs whatever code its clients send).

    python -m replicate.study.loopback start --head --port 6379 --num-cpus 2
    python -m replicate.study.loopback start --address 127.0.0.1:6379 --num-cpus 2
    python -m replicate.study.loopback stop

``start`` gets ``--node-ip-address=127.0.0.1`` and ``--disable-usage-stats`` unless given, and
the head node ``--include-dashboard=false``; the other arguments are Ray's (``ray start --help``).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

__all__ = [
    "LOOPBACK",
    "bind_to_loopback",
    "is_loopback",
    "main",
    "ray_arguments",
]

LOOPBACK = "127.0.0.1"
_LOCAL_NAMES = {"127.0.0.1", "localhost", "::1"}


def is_loopback(address: str | None) -> bool:
    """Whether ``address`` (``host`` or ``host:port``) names this machine's loopback."""
    if not address:
        return False
    host = address.rsplit(":", 1)[0] if address.count(":") == 1 else address
    return host.strip("[]") in _LOCAL_NAMES


def bind_to_loopback() -> None:
    """Make Ray keep 127.0.0.1 as this node's address (instead of the machine's IP), so that the
    servers it starts from this process listen on loopback only. Patches two functions of
    ``ray._private.services`` (Ray 2.58; checked by the tests, which fail if a server of a
    loopback cluster listens elsewhere)."""
    from ray._private import services

    resolve = services.resolve_ip_for_localhost

    def keep_loopback(host: str) -> str:
        return LOOPBACK if host in _LOCAL_NAMES else resolve(host)

    services.resolve_ip_for_localhost = keep_loopback
    services.get_node_ip_address = lambda address=None: LOOPBACK


def ray_arguments(argv: Sequence[str]) -> list[str]:
    """``argv`` for Ray's CLI, with ``start`` pinned to loopback, no dashboard, no usage stats."""
    args = list(argv)
    if args[:1] == ["start"]:
        given = " ".join(args)
        if "--node-ip-address" in given and f"--node-ip-address={LOOPBACK}" not in args:
            raise SystemExit(
                "replicate.study.loopback binds Ray to 127.0.0.1; for another address use "
                "Ray's own `ray start`"
            )
        defaults = {
            "--node-ip-address": f"--node-ip-address={LOOPBACK}",
            "--disable-usage-stats": "--disable-usage-stats",
        }
        if "--head" in args:  # Ray accepts the dashboard's flag on the head node only
            defaults["--include-dashboard"] = "--include-dashboard=false"
        args += [flag for option, flag in defaults.items() if option not in given]
    return args


def main(argv: Sequence[str] | None = None) -> None:
    bind_to_loopback()
    from ray.scripts.scripts import main as ray_main

    sys.argv = ["ray", *ray_arguments(sys.argv[1:] if argv is None else argv)]
    ray_main()


if __name__ == "__main__":
    main()
