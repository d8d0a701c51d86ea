"""Test hosts in network namespaces: a hub with a Linux bridge and one veth per host, packet
loss with nftables ``numgen random``, cut links, and a teardown that leaves nothing behind.

Topology (all of it inside namespaces this module creates; nothing is routed outside)::

    <prefix>-hub:  bridge br0 <- h-<host> (one port per host)
    <prefix>-<host>: eth0 = 10.203.<subnet>.<10 + i>/24, lo, multicast via eth0

Needs root, ``ip`` (iproute2) and ``nft`` (Debian package ``nftables``). Namespace names carry
the creating pid, so concurrent runs never share one; :func:`remove_stale` deletes namespaces
of this prefix whose creating process is gone (a run killed before its teardown).
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
from typing import Dict, List, Mapping, Optional, Sequence

PREFIX = 'cjfnet'
_TIMEOUT = 10.0


def missing_requirements() -> List[str]:
    """What this machine lacks for namespace tests (empty when all is there)."""
    missing = []
    if os.geteuid() != 0:
        missing.append('root (network namespaces and nftables need CAP_NET_ADMIN)')
    if shutil.which('ip') is None:
        missing.append('the ip command (apt-get install -y iproute2)')
    if shutil.which('nft') is None:
        missing.append('the nft command (apt-get install -y nftables)')
    return missing


def _run(*args: str, input_text: Optional[str] = None, check: bool = True) -> str:
    res = subprocess.run(list(args), input=input_text, capture_output=True, text=True,
                         timeout=_TIMEOUT)
    if check and res.returncode != 0:
        raise RuntimeError(f'{" ".join(args)} failed ({res.returncode}): '
                           f'{res.stderr.strip() or res.stdout.strip()}')
    return res.stdout


def list_namespaces() -> List[str]:
    """Names of the network namespaces that exist now."""
    out = _run('ip', 'netns', 'list', check=False)
    return [line.split()[0] for line in out.splitlines() if line.strip()]


def remove_stale(prefix: str = PREFIX) -> List[str]:
    """Delete namespaces ``<prefix><pid>-*`` left by a process that no longer exists."""
    removed = []
    for ns in list_namespaces():
        m = re.fullmatch(rf'{re.escape(prefix)}(\d+)-\w+', ns)
        if m and not os.path.exists(f'/proc/{m.group(1)}'):
            _run('ip', 'netns', 'del', ns, check=False)
            removed.append(ns)
    return removed


class Lab:
    """Hosts joined by a bridge in a hub namespace; use as a context manager (teardown on
    exit, also on failure)."""

    def __init__(self, hosts: Sequence[str], subnet: int = 1, prefix: str = PREFIX) -> None:
        if not 0 <= subnet <= 255:
            raise ValueError(f'subnet {subnet} is not an octet')
        self.tag = f'{prefix}{os.getpid()}'
        self.hosts = list(hosts)
        self.hub = f'{self.tag}-hub'
        self.ns: Dict[str, str] = {h: f'{self.tag}-{h}' for h in hosts}
        self.addr: Dict[str, str] = {h: f'10.203.{subnet}.{10 + i}'
                                     for i, h in enumerate(hosts)}
        self.created: List[str] = []
        self.procs: List[subprocess.Popen] = []

    # ---------------------------------------------------------------- lifecycle
    def __enter__(self) -> 'Lab':
        try:
            self.up()
        except BaseException:
            self.down()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.down()

    def _add_ns(self, name: str) -> None:
        _run('ip', 'netns', 'add', name)
        self.created.append(name)
        _run('ip', '-n', name, 'link', 'set', 'lo', 'up')

    def up(self) -> None:
        """Create the hub, the hosts, their veths and addresses."""
        self._add_ns(self.hub)
        _run('ip', '-n', self.hub, 'link', 'add', 'br0', 'type', 'bridge', 'stp_state', '0',
             'mcast_snooping', '0', 'forward_delay', '0')
        _run('ip', '-n', self.hub, 'link', 'set', 'br0', 'up')
        for host in self.hosts:
            ns, port = self.ns[host], self.port(host)
            self._add_ns(ns)
            # created inside the host namespace, the peer moved straight into the hub: no
            # device ever appears in the namespace of the test process
            _run('ip', '-n', ns, 'link', 'add', 'eth0', 'type', 'veth', 'peer', 'name', port,
                 'netns', self.hub)
            _run('ip', '-n', self.hub, 'link', 'set', port, 'master', 'br0')
            _run('ip', '-n', self.hub, 'link', 'set', port, 'up')
            _run('ip', '-n', ns, 'addr', 'add', f'{self.addr[host]}/24', 'dev', 'eth0')
            _run('ip', '-n', ns, 'link', 'set', 'eth0', 'up')
            # DDS discovery multicasts to 239.255.0.1: route it to the veth, never elsewhere
            _run('ip', '-n', ns, 'route', 'add', '224.0.0.0/4', 'dev', 'eth0')

    def down(self) -> None:
        """Kill what :meth:`spawn` started, then delete every namespace this lab created
        (their veths go with them)."""
        for proc in self.procs:
            kill(proc)
        for ns in reversed(self.created):
            _run('ip', 'netns', 'del', ns, check=False)
        self.created.clear()

    def leftovers(self) -> List[str]:
        """Namespaces of this lab that still exist (empty after :meth:`down`)."""
        return [ns for ns in list_namespaces() if ns.startswith(self.tag + '-')]

    # ---------------------------------------------------------------- use
    def port(self, host: str) -> str:
        """The hub-side veth of ``host`` (at most 15 characters)."""
        return f'h-{host}'[:15]

    def exec_prefix(self, host: str) -> List[str]:
        """argv prefix that runs a command inside ``host``'s namespace."""
        return ['ip', 'netns', 'exec', self.ns[host]]

    def spawn(self, host: str, argv: Sequence[str], env: Mapping[str, str],
              **popen_kwargs: object) -> subprocess.Popen:
        """Start ``argv`` inside ``host``'s namespace (``ip netns exec`` execs it, so the
        Popen's pid is the command's); :meth:`down` kills it, and so does the kernel if the
        test process dies first (``PR_SET_PDEATHSIG``, kept across exec)."""
        proc = subprocess.Popen(self.exec_prefix(host) + list(argv), env=dict(env),
                                preexec_fn=_die_with_parent, **popen_kwargs)
        self.procs.append(proc)
        return proc

    def set_loss(self, host: str, percent: int) -> None:
        """Drop ``percent`` % of the packets in and out of ``host``'s eth0 (0 = none)."""
        if not 0 <= percent <= 100:
            raise ValueError(f'loss {percent} % is not a percentage')
        match = '' if percent == 100 else f'numgen random mod 100 < {percent} '
        rules = ['table inet cjf_loss {',
                 '  chain input { type filter hook input priority 0; policy accept;',
                 f'    iifname "eth0" {match}counter drop',
                 '  }',
                 '  chain output { type filter hook output priority 0; policy accept;',
                 f'    oifname "eth0" {match}counter drop',
                 '  }',
                 '}']
        self.clear_loss(host)
        if percent > 0:
            _run('ip', 'netns', 'exec', self.ns[host], 'nft', '-f', '-',
                 input_text='\n'.join(rules) + '\n')

    def clear_loss(self, host: str) -> None:
        """Remove the loss rules of ``host`` (no error when there are none)."""
        _run('ip', 'netns', 'exec', self.ns[host], 'nft', 'delete', 'table', 'inet',
             'cjf_loss', check=False)

    def counters(self, host: str) -> str:
        """The nftables ruleset of ``host`` (for failure messages)."""
        return _run('ip', 'netns', 'exec', self.ns[host], 'nft', 'list', 'ruleset',
                    check=False)

    def set_link(self, host: str, up: bool) -> None:
        """Cut (``up=False``) or restore ``host``'s link at the hub side; the host keeps its
        address and routes (its eth0 only loses carrier)."""
        _run('ip', '-n', self.hub, 'link', 'set', self.port(host), 'up' if up else 'down')


def kill(proc: subprocess.Popen) -> None:
    """SIGKILL ``proc`` if it still runs, and reap it."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGKILL)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            pass


def _die_with_parent() -> None:
    """In the child before exec: SIGKILL when the parent dies (Linux prctl)."""
    import ctypes
    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
