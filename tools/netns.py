"""Two hosts on one machine: two Linux network namespaces joined by a veth pair (root, `ip`),
each with loopback, one address on a /24 and a multicast route (DDS discovery), for tests
and benches of cells on other hosts. Nothing but the two namespaces' veth ends joins them.

    with host_pair("pc") as (a, b):
        subprocess.run([*a.exec, "pickcell", ...])
"""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Host:
    """One namespace: its name, its address on the pair's link and its veth end."""

    name: str
    address: str
    device: str

    @property
    def exec(self) -> list[str]:
        """The command prefix that runs a program in this namespace."""
        return ["ip", "netns", "exec", self.name]

    def bytes_sent(self) -> int:
        """Bytes sent so far over its end of the link (the kernel's counter)."""
        out = subprocess.run([*self.exec, "cat", f"/sys/class/net/{self.device}/statistics/tx_bytes"], capture_output=True, text=True)
        return int(out.stdout)


def unavailable() -> str:
    """Why two namespaces cannot be made here ('' if they can)."""
    if shutil.which("ip") is None:
        return "the `ip` command (iproute2) is not installed"
    if os.geteuid() != 0:
        return "network namespaces need root (`ip netns add`)"
    if not Path("/var/run/netns").exists() and not os.access("/var/run", os.W_OK):
        return "/var/run is not writable"
    return ""


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True)


@contextmanager
def host_pair(tag: str) -> Iterator[tuple[Host, Host]]:
    """Namespaces <tag><pid>a and <tag><pid>b joined by a veth pair on 10.X.Y.0/24 (X, Y from
    the pid, so parallel runs do not meet); deleted on exit (their veth ends with them).
    OSError (with ip's message) if they cannot be made."""
    pid = os.getpid()
    net = f"10.{200 + pid % 50}.{pid // 50 % 250}"
    a = Host(f"{tag}{pid}a", f"{net}.1", f"{tag}{pid}va"[:15])
    b = Host(f"{tag}{pid}b", f"{net}.2", f"{tag}{pid}vb"[:15])
    made: list[str] = []
    try:
        for host in (a, b):
            _ip("netns", "add", host.name)
            made.append(host.name)
        _ip("link", "add", a.device, "type", "veth", "peer", "name", b.device)
        for host in (a, b):
            _ip("link", "set", host.device, "netns", host.name)
            _ip("-n", host.name, "addr", "add", f"{host.address}/24", "dev", host.device)
            _ip("-n", host.name, "link", "set", "lo", "up")
            _ip("-n", host.name, "link", "set", host.device, "up")
            _ip("-n", host.name, "route", "add", "224.0.0.0/4", "dev", host.device)
    except subprocess.CalledProcessError as err:
        for name in made:
            subprocess.run(["ip", "netns", "del", name], capture_output=True)
        raise OSError(f"could not make network namespaces: {' '.join(err.cmd)}: {err.stderr.strip()}") from err
    try:
        yield a, b
    finally:
        for name in made:
            subprocess.run(["ip", "netns", "del", name], capture_output=True)
