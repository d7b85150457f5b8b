"""ROS domains for the tests' graphs: a block of its own for each test process.

A test adds its own offset (0 to OFFSETS - 1) to ``free_domain_id()``. Each pytest-xdist
worker (``PYTEST_XDIST_WORKER`` gw<k>) takes the k-th block of OFFSETS domains, and the
blocks of one test session start at the same spread, drawn from its run id (or the pid
without xdist), so that two sessions on one host seldom meet. Every id stays within ROS's
0-232 for up to MAX_WORKERS workers.
"""

from __future__ import annotations

import os
import zlib

FIRST, SPREAD, OFFSETS, MAX_WORKERS = 101, 10, 40, 3  # 101 + 9 + 40 * 2 + 39 = 229


def worker_index() -> int:
    """This process's pytest-xdist worker number (0 when the suite runs in one process)."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    k = int(worker.removeprefix("gw"))
    if k >= MAX_WORKERS:
        raise RuntimeError(f"the tests' ROS domains hold {MAX_WORKERS} workers, this is {worker}: run with -n {MAX_WORKERS} or fewer")
    return k


def free_domain_id() -> int:
    """The first ROS_DOMAIN_ID of this test process's block (valid with any offset below OFFSETS)."""
    session = os.environ.get("PYTEST_XDIST_TESTRUNUID") or str(os.getpid())
    return FIRST + zlib.crc32(session.encode()) % SPREAD + OFFSETS * worker_index()
