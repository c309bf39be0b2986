"""The loop across two hosts: motor_sim in one network namespace, the control in another.

``scripts/across_hosts.py`` joins two namespaces by a veth pair, with addresses that exist
only inside them and Fast DDS over UDPv4 only. Here the loop closes in lock-step across that
link and gives the same commands, bit for bit, as the same bring-up on one host; discovery and
data went over the link (its byte counters); and the namespaces are gone afterwards. Where
namespaces cannot be made (not root, a container without the permission) the test skips and
says why.
"""

from __future__ import annotations

import importlib
from pathlib import Path
import sys

import pytest

SCRIPTS = Path(__file__).resolve().parents[1] / 'scripts'
if str(SCRIPTS) not in sys.path:
    sys.path.insert(0, str(SCRIPTS))
across_hosts = importlib.import_module('across_hosts')

REASON = across_hosts.unavailable_reason()

# 0.3 s at 1 kHz: the paper_noisy loop switches at 0.274 s, so this checks the initial
# gains, the estimator's every sample and the switch; the bit-for-bit comparison holds the
# whole record to the one-host run.
DURATION_S = 0.3
SAMPLES = 301


@pytest.mark.skipif(REASON is not None, reason=f'two hosts cannot be made here: {REASON}')
def test_the_loop_closes_across_two_hosts_as_on_one(tmp_path: Path) -> None:
    result = across_hosts.lockstep_check(tmp_path, duration_s=DURATION_S)
    across, one_host = result['across'], result['one_host']
    assert across['exit_code'] == 0, across['stderr_tail']
    assert one_host['exit_code'] == 0, one_host['stderr_tail']
    assert across['result']['status'] == 'done', across['result']
    assert result['samples'] == SAMPLES
    assert result['identical']
    # Every sample crossed the link both ways: an encoder message out, a command back, each
    # larger than 100 bytes on the wire (RTPS header, JointState with one joint).
    sent, received = result['link_bytes']
    assert sent > 100 * SAMPLES and received > 100 * SAMPLES
    assert result['namespaces_removed']


@pytest.mark.skipif(REASON is not None, reason=f'two hosts cannot be made here: {REASON}')
def test_the_two_hosts_are_removed_when_the_body_fails() -> None:
    hosts = across_hosts.TwoHosts()
    with pytest.raises(RuntimeError):
        with hosts:
            assert hosts.exists()
            raise RuntimeError('the body failed')
    assert not hosts.exists()


@pytest.mark.parametrize('prefix', ['recorder=taskset -c 1', 'motor_sim', 'motor_sim=  '])
def test_a_prefix_that_names_no_process_or_no_command_is_refused(prefix: str, capsys) -> None:
    from dc_motor_bringup import bringup

    with pytest.raises(SystemExit) as refused:
        bringup.main(['--prefix', prefix, '--out', '/nonexistent/never/written'])
    assert refused.value.code == 2
    assert 'expected PROCESS=COMMAND' in capsys.readouterr().err
