"""The graph across two hosts: the driver in one network namespace, the control in another.

DDS is the distributed engine of ROS 2, so the driver and the control process need not share a
machine. This script makes two hosts on one machine: two network namespaces joined by a veth
pair, each with one address of a private /30 that exists only inside them (nothing on the
machine's own interfaces routes to it), and Fast DDS restricted to UDPv4 (no shared memory,
which would cross the namespaces through /dev/shm). Discovery and data cross the link and
nothing else; the link's byte counters show it.

In the control host the bring-up runs the recorder and ``adaptive_loop`` (the estimator and
the controller in one process, the recommended deployment); ``motor_sim`` is started in the
driver host through the bring-up's ``--prefix`` (``ip netns exec DRIVER``). Two checks:

- **lock-step**: the loop closes across the link with the same commands, bit for bit, as the
  same bring-up on one host (both runs in this invocation, so on the same CPU);
- **real time at 1 kHz** across the link, beside the same deployment on one host in the same
  run (the baseline: the machine is shared and its load varies).

``python scripts/across_hosts.py`` prints the table and writes the ``across_hosts`` block of
``docs/benchmarks.md`` (``--no-docs`` leaves it). It needs root (``ip netns add``);
``tests/test_across_hosts.py`` runs the lock-step check and skips with the reason where
namespaces cannot be made.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import json
import math
import os
from pathlib import Path
import random
import shlex
import shutil
import subprocess
import sys
import tempfile
from types import TracebackType
from typing import Any, Dict, List, Optional, Sequence, Tuple, Type

ROOT = Path(__file__).resolve().parents[1]

# Fast DDS with UDPv4 alone: the builtin shared-memory transport would carry the data between
# the namespaces through /dev/shm (one machine, one machine id), past the link under test.
# The initial announcements are the bring-up's discovery profile's (config/fastdds_discovery.xml).
FASTDDS_UDP_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>udp_only</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="across_hosts" is_default_profile="true">
    <rtps>
      <userTransports><transport_id>udp_only</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>30</count>
            <period><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
"""


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    return subprocess.run(['ip', *args], check=check, capture_output=True, text=True)


def _host_addresses() -> set[str]:
    """IPv4 networks (first three octets) in use on this host's interfaces."""
    shown = _ip('-j', '-4', 'addr', 'show', check=False)
    used: set[str] = set()
    try:
        for link in json.loads(shown.stdout or '[]'):
            for address in link.get('addr_info', []):
                used.add(address['local'].rsplit('.', 1)[0])
    except (ValueError, KeyError):
        pass
    return used


def unavailable_reason() -> Optional[str]:
    """Why two network namespaces cannot be made here, or None if they can."""
    if shutil.which('ip') is None:
        return 'no `ip` command (iproute2)'
    if os.geteuid() != 0:
        return 'network namespaces need root (`ip netns add`)'
    name = f'dcm-probe-{os.getpid()}'
    made = _ip('netns', 'add', name, check=False)
    if made.returncode != 0:
        return f'`ip netns add` is not permitted here: {made.stderr.strip()}'
    _ip('netns', 'del', name, check=False)
    return None


@dataclass
class Host:
    """One of the two namespaces: its name, its end of the link and its address."""

    namespace: str
    interface: str
    address: str

    def prefix(self) -> List[str]:
        """Return the command prefix that runs a program in this host."""
        return ['ip', 'netns', 'exec', self.namespace]


class TwoHosts:
    """Two network namespaces joined by a veth pair; removed on exit, whatever happened.

    ``driver`` and ``control`` are the two hosts; ``link_bytes()`` the bytes the driver's end
    of the link has sent and received.
    """

    def __init__(self) -> None:
        tag = f'{os.getpid() % 10000}{random.randrange(100):02d}'
        used = _host_addresses()
        subnet = next(f'10.213.{third}' for third in random.sample(range(256), 256)
                      if f'10.213.{third}' not in used)
        self.driver = Host(f'dcm-driver-{tag}', f'dcmd{tag}', f'{subnet}.1')
        self.control = Host(f'dcm-control-{tag}', f'dcmc{tag}', f'{subnet}.2')
        self._made: List[str] = []

    def __enter__(self) -> 'TwoHosts':
        try:
            for host in (self.driver, self.control):
                _ip('netns', 'add', host.namespace)
                self._made.append(host.namespace)
            _ip('link', 'add', self.driver.interface, 'type', 'veth', 'peer', 'name',
                self.control.interface)
            for host in (self.driver, self.control):
                _ip('link', 'set', host.interface, 'netns', host.namespace)
                _ip('-n', host.namespace, 'addr', 'add', f'{host.address}/30', 'dev',
                    host.interface)
                _ip('-n', host.namespace, 'link', 'set', 'lo', 'up')
                _ip('-n', host.namespace, 'link', 'set', host.interface, 'up')
                # Everything, discovery's multicast included, leaves by the link.
                _ip('-n', host.namespace, 'route', 'add', 'default', 'dev', host.interface)
        except BaseException:
            self.remove()
            raise
        return self

    def __exit__(self, kind: Optional[Type[BaseException]], error: Optional[BaseException],
                 trace: Optional[TracebackType]) -> None:
        self.remove()

    def remove(self) -> None:
        """Delete the namespaces (their veth ends and addresses go with them)."""
        while self._made:
            _ip('netns', 'del', self._made.pop(), check=False)

    def exists(self) -> bool:
        """Whether either namespace is still there."""
        listed = _ip('netns', 'list', check=False).stdout
        return any(host.namespace in listed.split()
                   for host in (self.driver, self.control))

    def link_bytes(self) -> Tuple[int, int]:
        """(sent, received) bytes of the driver's end of the link."""
        shown = _ip('-n', self.driver.namespace, '-j', '-s', 'link', 'show',
                    self.driver.interface)
        stats = json.loads(shown.stdout)[0]['stats64']
        return int(stats['tx']['bytes']), int(stats['rx']['bytes'])


def write_profile(folder: Path) -> Path:
    """Write the UDPv4-only Fast DDS profile into ``folder``; return its path."""
    path = folder / 'fastdds_udp_only.xml'
    path.write_text(FASTDDS_UDP_PROFILE)
    return path


def bringup_command(out: Path, duration_s: float, realtime: bool,
                    driver_prefix: Optional[Sequence[str]] = None,
                    scenario: str = 'paper_noisy', rate_hz: Optional[float] = None
                    ) -> List[str]:
    """Return the bring-up in the recommended deployment, the driver behind a prefix."""
    command = [sys.executable, '-m', 'dc_motor_bringup.bringup', '--scenario', scenario,
               '--duration', f'{duration_s:g}', '--out', str(out), '--layout', 'two-process',
               '--force', '--quiet']
    if realtime:
        command.append('--realtime')
    if rate_hz is not None:
        command += ['--rate', f'{rate_hz:g}']
    if driver_prefix:
        command += ['--prefix', f'motor_sim={shlex.join(driver_prefix)}']
    return command


def run_bringup(command: Sequence[str], env: Dict[str, str], timeout_s: float
                ) -> Dict[str, Any]:
    """Run a bring-up command; return its run.json (with the exit code and stderr's tail)."""
    out = Path(command[command.index('--out') + 1])
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=timeout_s)
    info: Dict[str, Any] = {}
    if (out / 'run.json').is_file():
        info = json.loads((out / 'run.json').read_text())
    info['exit_code'] = done.returncode
    info['stderr_tail'] = done.stderr[-2000:]
    return info


def commands_of(bag: Path) -> Dict[int, float]:
    """Return the voltage of each stamp of voltage_command in ``bag`` (ns -> V)."""
    from dc_motor_bringup.bag_reader import load_recording

    command = load_recording(bag).command
    return {int(round(t * 1e9)): float(v) for t, v in zip(command.t, command.values['voltage'])}


def environment(profile: Path, domain: int) -> Dict[str, str]:
    """Return the environment of a bring-up: its own domain, UDP over the subnet."""
    env = dict(os.environ)
    env.update({'ROS_DOMAIN_ID': str(domain), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
                'FASTRTPS_DEFAULT_PROFILES_FILE': str(profile)})
    env.pop('FASTDDS_DEFAULT_PROFILES_FILE', None)
    env.pop('ROS_STATIC_PEERS', None)
    return env


def run_both(folder: Path, label: str, duration_s: float, realtime: bool, timeout_s: float,
             rate_hz: Optional[float] = None, domain: int = 0) -> Dict[str, Any]:
    """Run the bring-up across the link, then the same on one host, with the same profile.

    Returns a dict: ``across`` and ``one_host`` (run.json of each, in ``folder/label_across``
    and ``folder/label_one_host``), ``link_bytes`` (sent, received by the driver over the
    run across the link), ``namespaces_removed``.
    """
    domain = domain or 100 + os.getpid() % 100
    profile = write_profile(folder)
    with TwoHosts() as hosts:
        before = hosts.link_bytes()
        across = run_bringup(
            hosts.control.prefix() + bringup_command(folder / f'{label}_across', duration_s,
                                                     realtime, hosts.driver.prefix(),
                                                     rate_hz=rate_hz),
            environment(profile, domain), timeout_s)
        after = hosts.link_bytes()
    one_host = run_bringup(
        bringup_command(folder / f'{label}_one_host', duration_s, realtime, rate_hz=rate_hz),
        environment(profile, domain + 1), timeout_s)
    return {'across': across, 'one_host': one_host,
            'link_bytes': [a - b for a, b in zip(after, before)],
            'namespaces_removed': not hosts.exists()}


def lockstep_check(folder: Path, duration_s: float = 0.3, timeout_s: float = 180.0,
                   domain: int = 0) -> Dict[str, Any]:
    """Close the loop in lock-step across the link and on one host; compare the commands.

    Returns the dict of :func:`run_both` with ``samples`` and ``identical`` (the same voltage
    at every stamp, bit for bit) once both runs are done.
    """
    result = run_both(folder, 'lockstep', duration_s, False, timeout_s, domain=domain)
    if result['across']['exit_code'] == 0 and result['one_host']['exit_code'] == 0:
        left = commands_of(folder / 'lockstep_across' / 'bag')
        result['samples'] = len(left)
        result['identical'] = left == commands_of(folder / 'lockstep_one_host' / 'bag')
    return result


def realtime_rows(folder: Path, seconds: float, rate_hz: float = 1000.0) -> Dict[str, Any]:
    """paper_noisy in real time across the link and on one host (:func:`run_both`)."""
    return run_both(folder, 'realtime', seconds, True, 120.0 + 3 * seconds, rate_hz=rate_hz)


def _f(value: Any, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return '-'
    return f'{value:.{digits}g}' if isinstance(value, float) else str(value)


def table(lockstep: Dict[str, Any], rows: Dict[str, Any], seconds: float) -> str:
    """Markdown of both checks."""
    lines = ['# The graph across two hosts', '',
             'motor_sim in one network namespace, the bring-up (recorder + adaptive_loop) in '
             'another, joined by a veth pair; Fast DDS over UDPv4 only. paper_noisy.', '',
             '| check | samples | result | bytes over the link (sent / received by the '
             'driver) |', '|---|---|---|---|']
    identical = lockstep.get('identical')
    verdict = ('the same commands as on one host, bit for bit' if identical else
               'commands differ from one host' if identical is False else
               f'failed: {lockstep["across"].get("stderr_tail", "")[-200:]!r}')
    sent, received = lockstep['link_bytes']
    lines.append(f'| lock-step | {lockstep.get("samples", "-")} | {verdict} | '
                 f'{sent} / {received} |')
    lines += ['', f'Real time, {seconds:g} s at 1 kHz, the recommended deployment, recorded by '
              'the bring-up; the one-host run uses the same UDPv4-only profile (no shared '
              'memory), so that only the link differs:', '',
              '| hosts | samples | missed deadlines | latency p50 / p99 / max, ms | stale '
              'commands | load avg |', '|---|---|---|---|---|---|']
    for key, name in (('one_host', 'one host (baseline)'), ('across', 'across the link')):
        figures = (rows[key].get('result') or {}).get('realtime')
        if rows[key]['exit_code'] != 0 or not figures:
            lines.append(f'| {name} | failed: {rows[key].get("stderr_tail", "")[-120:]!r} '
                         '| | | | |')
            continue
        deadlines = figures['deadlines'] or 0
        missed = (figures['deadline_misses'] / deadlines) if deadlines else math.nan
        latency = figures['latency_ms']
        lines.append(f'| {name} | {figures["samples"]} | {100 * missed:.2f} % | '
                     f'{_f(latency["p50"])} / {_f(latency["p99"])} / {_f(latency["max"])} | '
                     f'{figures["stale_commands"]} | {figures["load_average"]:.2f} |')
    return '\n'.join(lines) + '\n'


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Command line: both checks, the table, the docs block."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=10.0,
                        help='real-time run length [s] (default %(default)s)')
    parser.add_argument('--lockstep-seconds', type=float, default=1.0,
                        help='lock-step run length [s] (default %(default)s: past the switch)')
    parser.add_argument('--out', type=Path, default=None, help='keep the runs here')
    parser.add_argument('--no-docs', action='store_true',
                        help='leave docs/benchmarks.md as it is')
    options = parser.parse_args(argv)
    reason = unavailable_reason()
    if reason is not None:
        print(f'across_hosts: {reason}', file=sys.stderr)
        return 2
    folder = options.out or Path(tempfile.mkdtemp(prefix='across_hosts_'))
    folder.mkdir(parents=True, exist_ok=True)
    print('[across_hosts] lock-step across the link and on one host', file=sys.stderr)
    lockstep = lockstep_check(folder, options.lockstep_seconds)
    print(f'[across_hosts] real time at 1 kHz, {options.seconds:g} s each', file=sys.stderr)
    rows = realtime_rows(folder, options.seconds)
    markdown = table(lockstep, rows, options.seconds)
    print(markdown)
    (folder / 'across_hosts.json').write_text(json.dumps(
        {'lockstep': lockstep, 'realtime': rows}, indent=1, default=str))
    if not options.no_docs:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from benchmark_docs import update_block

        update_block('across_hosts', markdown, ['python', 'scripts/across_hosts.py',
                                                *(argv if argv is not None else sys.argv[1:])])
    return 0 if lockstep.get('identical') else 1


if __name__ == '__main__':
    sys.exit(main())
