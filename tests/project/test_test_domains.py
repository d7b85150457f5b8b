"""The tests' ROS domains: every offset a test adds fits its worker's block, and every block
stays within ROS's 0-232, so parallel workers never share a domain."""

from __future__ import annotations

import itertools
import re
from pathlib import Path

import domains
import pytest

TESTS = Path(__file__).resolve().parents[1]
OFFSET = re.compile(r"(?:free_domain_id\(\)\s*\+|netns_domain\(|_run\(\[[^\]]*\],)\s*(\d+)")


def test_every_literal_offset_fits_a_workers_block() -> None:
    found = {}
    for path in TESTS.rglob("*.py"):
        for match in OFFSET.finditer(path.read_text()):
            found.setdefault(int(match.group(1)), []).append(path.name)
    assert len(found) > 20, f"the offsets are no longer found where they were: {sorted(found)}"
    too_large = {offset: files for offset, files in found.items() if offset >= domains.OFFSETS}
    assert not too_large, f"offsets past the block of {domains.OFFSETS} domains: {too_large}"


def test_the_last_workers_block_stays_within_ros_domains() -> None:
    last = domains.FIRST + domains.SPREAD - 1 + domains.OFFSETS * (domains.MAX_WORKERS - 1) + domains.OFFSETS - 1
    assert last <= 232
    assert domains.FIRST - 100 >= 1  # netns_domain's range


def test_workers_get_disjoint_blocks(monkeypatch) -> None:
    monkeypatch.setenv("PYTEST_XDIST_TESTRUNUID", "abc")
    starts = []
    for k in range(domains.MAX_WORKERS):
        monkeypatch.setenv("PYTEST_XDIST_WORKER", f"gw{k}")
        starts.append(domains.free_domain_id())
    assert [b - a for a, b in itertools.pairwise(starts)] == [domains.OFFSETS] * (domains.MAX_WORKERS - 1)
    monkeypatch.setenv("PYTEST_XDIST_WORKER", f"gw{domains.MAX_WORKERS}")
    with pytest.raises(RuntimeError, match=f"-n {domains.MAX_WORKERS} or fewer"):
        domains.free_domain_id()
