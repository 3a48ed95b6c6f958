"""200 ``replan`` service calls at once: each is answered, with its outcome or as busy.

Before: the service callback waited for its solve in a mutually exclusive group, so the
other requests waited in the service's 10-deep request queue (the rest of a burst was
dropped) and were then served one solve after the other: most calls were never answered.
Now the service keeps every request (KEEP_ALL) and answers a call that comes while another
one waits for its solve at once, as busy.

The 200 clients (in the test's probe node; all wait until the service is discovered before
any call is made) use a KEEP_ALL response queue: rmw_fastrtps delivers every response of a
service to the response reader of every client, so with the default depth of 10 a burst of
200 answers pushes most clients' own answer out of their queue before they take it (with a
trivial busy-refusing service: 30 of 200 default-QoS clients got their answer, 200 of 200
KEEP_ALL clients).  That is on the client side; docs/reliability.md says so.

A response can also be lost before the server has discovered the client's response reader:
rmw_fastrtps waits 100 ms for it and then drops the response (rclpy warns "failed to send
response (timeout)").  ``wait_for_service`` only proves the client's side of the match.  So
the test calls as a client with a timeout would: a call without an answer is made again, at
most RETRIES times in all, and the planner's log is part of every failure message.
"""

import time

from process_harness import NodeProcess, Probe
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

pytestmark = pytest.mark.ros

CALLS = 200
RETRIES = 3          # calls made again after CALL_WAIT_S without an answer (lost responses)
CALL_WAIT_S = 40.0
CLIENT_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)


def _served_ok(answer):
    return answer.success or answer.message.startswith('no replan: the mission has')


@pytest.fixture
def planner(tmp_path):
    # the mission starts in an hour (pinned start, wall ROS time): a replan is always
    # possible, whatever the machine load makes the start-up and the burst take (with the
    # start at the first plan, a 30 s mission could be over before the burst was served,
    # and then no call succeeds)
    proc = NodeProcess('planner', tmp_path, {'scenario.duration_s': 30.0,
                                             'replan.deviation_m': 1e4,
                                             'mission.start_time_s': time.time() + 3600.0})
    proc.start()
    yield proc
    assert proc.stop() == 0, proc.log()


def _busy(answer):
    return not answer.success and answer.message.startswith('busy')


def _call_until_answered(probe, client, retries, served=False):
    """Call until an answer comes (CALL_WAIT_S each); return (future, retries left).

    ``served``: a busy answer (a lost call still being served) counts as none, too.
    """
    while True:
        fut = client.call_async(Trigger.Request())
        answered = probe.spin_until(fut.done, CALL_WAIT_S)
        if retries == 0 or (answered and not (served and _busy(fut.result()))):
            return fut, retries
        retries -= 1
        if answered:        # busy: the lost call is still being served; let it end
            probe.spin_until(lambda: False, 2.0)


def test_a_burst_of_replan_calls_is_answered_or_refused_as_busy(planner):
    probe = Probe('replan_burst_probe')
    try:
        clients = [probe.node.create_client(Trigger, 'replan', qos_profile=CLIENT_QOS)
                   for _ in range(CALLS)]
        for client in clients:
            assert client.wait_for_service(timeout_sec=60.0)
        # the initial plan first: a call before it would wait for the initial solve
        first, retries = _call_until_answered(probe, clients[0], RETRIES, served=True)
        assert first.done(), 'no answer to a single call:\n' + planner.log()[-4000:]
        futures = [client.call_async(Trigger.Request()) for client in clients]
        probe.spin_until(lambda: all(f.done() for f in futures), 180.0)
        for i, fut in enumerate(futures):
            if not fut.done() and retries > 0:     # a lost response: call again
                futures[i], retries = _call_until_answered(probe, clients[i], retries - 1)
        assert all(f.done() for f in futures), '{} of {} calls answered:\n{}'.format(
            sum(f.done() for f in futures), CALLS, planner.log()[-4000:])
        answers = [f.result() for f in futures]
        busy = [a for a in answers if _busy(a)]
        served = [a for a in answers if a not in busy]
        assert served, 'every call was refused'
        # a served call replanned, or was told that the mission is over (not expected here
        # with the pinned start; kept as an answer the service may give)
        assert all(_served_ok(a) for a in served), [a.message for a in served
                                                    if not _served_ok(a)]
        assert any(a.success for a in served)
        # once the burst is answered, a call is served again (not refused as busy)
        again, _ = _call_until_answered(probe, clients[-1], RETRIES, served=True)
        assert again.done(), 'no answer after the burst:\n' + planner.log()[-4000:]
        assert _served_ok(again.result()), again.result().message
    finally:
        probe.close()
