"""ROS domains held machine-wide, so that two twins (or two test modules) on one machine
never hear each other.

A :class:`DomainLease` is an exclusive claim on one ``ROS_DOMAIN_ID``: a lock file in
``<tmp>/hp-twin-ros-domains/`` held with ``flock`` for as long as the lease lives (the
kernel drops it when the holder dies, so a crashed job frees its domain). Ranges in use:
:data:`TEST_DOMAINS` for test modules, :data:`JOB_DOMAINS` for main jobs. Fast DDS derives
its UDP ports from the domain id (7400 + 250 x id and up): ids up to 101 keep them below
Linux's ephemeral port range (32768 and up), where an outgoing connection could take one.
"""

from __future__ import annotations

import fcntl
import os
import tempfile
import zlib
from pathlib import Path
from typing import IO

__all__ = ["TEST_DOMAINS", "JOB_DOMAINS", "DomainLease"]

#: Domains of test modules (0, the default of interactive use, is avoided).
TEST_DOMAINS = range(1, 61)
#: Domains a main job leases when ROS_DOMAIN_ID is not set.
JOB_DOMAINS = range(61, 102)


class DomainLease:
    """An exclusive claim on one ROS domain id, machine-wide.

    ``DomainLease(ids, seed)`` takes the first free id of ``ids``, starting at a position
    derived from ``seed`` (so concurrent claimants spread out); ``DomainLease.exactly(n)``
    claims ``n`` or raises RuntimeError when another holder has it.
    """

    def __init__(self, ids: range, seed: str = "") -> None:
        candidates = list(ids)
        if not candidates:
            raise ValueError("DomainLease: no domain ids to choose from")
        start = zlib.crc32(f"{os.getpid()}:{seed}".encode()) % len(candidates)
        for offset in range(len(candidates)):
            handle = self._try(candidates[(start + offset) % len(candidates)])
            if handle is not None:
                return
        raise RuntimeError(f"every ROS domain id {candidates[0]}..{candidates[-1]} is held by another job on this machine")

    @classmethod
    def exactly(cls, domain_id: int) -> DomainLease:
        lease = cls.__new__(cls)
        if lease._try(domain_id) is None:
            raise RuntimeError(f"ROS domain {domain_id} is held by another hp-twin job on this machine")
        return lease

    def _try(self, domain_id: int) -> IO[str] | None:
        lock_dir = Path(tempfile.gettempdir()) / "hp-twin-ros-domains"
        lock_dir.mkdir(exist_ok=True)
        handle = open(lock_dir / f"domain-{domain_id}.lock", "w")  # noqa: SIM115 (held for the lease's life)
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            return None
        self.domain_id = domain_id
        self._handle: IO[str] | None = handle
        return handle

    def release(self) -> None:
        handle = getattr(self, "_handle", None)
        if handle is not None:
            fcntl.flock(handle, fcntl.LOCK_UN)
            handle.close()
            self._handle = None

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()
