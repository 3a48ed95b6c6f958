"""The planner's ``replan_action`` (uavbc_interfaces/action/Replan): result, cancel, preemption.

In-process planner and action client over real DDS (wall-clock ROS time).  Cancel and
preemption are tested on requests that cannot have started: a planner with ``lockstep``
on and no ``/clock`` solves a replan only within a step, so a goal stays queued until it is
cancelled or preempted, whatever the machine's load.
"""


from inprocess_ros import InProcessRos, namespace_of, wait_for
import pytest


try:
    from rclpy.action import ActionClient
    from uavbc_interfaces.action import Replan
except ImportError:     # the interface package was built before the action
    Replan = None

pytestmark = [pytest.mark.ros, pytest.mark.skipif(
    Replan is None, reason='uavbc_interfaces has no Replan action: rebuild the interfaces '
    '(scripts/build_interfaces.py --prefix .venv, run by make test)')]

STATUS_SUCCEEDED = 4
STATUS_CANCELED = 5
STATUS_ABORTED = 6


class Env(InProcessRos):
    """In-process ROS (inprocess_ros): the planner and the probe's replan_action client."""

    def __init__(self, namespace: str, **overrides):
        """Start the planner with parameter ``overrides`` and the client."""
        super().__init__(namespace)
        self.planner = self.add_planner(**overrides)
        self.client = self.own(ActionClient(self.probe, Replan, 'replan_action'))
        self.feedback = []

    def send(self, reason: str = ''):
        assert self.client.wait_for_server(timeout_sec=30.0), 'no replan_action server'
        future = self.client.send_goal_async(Replan.Goal(reason=reason),
                                             feedback_callback=self.feedback.append)
        assert wait_for(future.done), 'goal not answered'
        handle = future.result()
        assert handle.accepted
        return handle


def result_of(handle):
    future = handle.get_result_async()
    assert wait_for(future.done, 120.0), 'no result'
    return future.result()


@pytest.fixture
def make_env(request):
    envs = []
    namespace = namespace_of(request)

    def make(**overrides):
        env = Env(namespace, scenario__duration_s=60.0, resume__wait_s=0.2, **overrides)
        envs.append(env)
        assert wait_for(lambda: env.planner.diagnostic_values()['plan_id'] == 0), 'no plan'
        return env
    yield make
    for env in envs:
        env.close()


def test_a_goal_replans_and_returns_the_new_plan(make_env):
    env = make_env()
    result = result_of(env.send('operator request'))
    assert result.status == STATUS_SUCCEEDED, result.result.message
    assert result.result.success
    assert result.result.plan_id == 1
    assert result.result.message.startswith('plan 1 published (replan action: operator request')
    assert env.planner.diagnostic_values()['last_replan_reason'] == \
        'replan action: operator request'
    assert {f.feedback.state for f in env.feedback} <= {'queued', 'solving'}
    assert env.feedback and env.feedback[0].feedback.state == 'queued'


def test_a_cancelled_goal_is_not_solved_and_keeps_the_plan(make_env):
    env = make_env(lockstep=True)    # no /clock: the replan waits for a step
    handle = env.send()
    assert wait_for(lambda: env.feedback), 'no feedback'
    assert env.feedback[0].feedback.state == 'queued'
    cancel = handle.cancel_goal_async()
    assert wait_for(cancel.done)
    result = result_of(handle)
    assert result.status == STATUS_CANCELED
    assert not result.result.success
    assert result.result.message == ('replan cancelled (cancelled by the replan_action '
                                     'client); keeping plan 0')
    assert result.result.plan_id == 0
    values = env.planner.diagnostic_values()
    assert values['plan_id'] == 0 and values['replans'] == 0
    assert values['failed_replans'] == 0


def test_a_new_goal_preempts_the_one_being_served(make_env):
    env = make_env(lockstep=True)
    first = env.send('first')
    assert wait_for(lambda: env.feedback)
    second = env.send('second')
    result = result_of(first)
    assert result.status == STATUS_ABORTED
    assert result.result.message == ('replan cancelled (preempted by a new replan_action '
                                     'goal); keeping plan 0')
    # the second goal is queued in its turn; cancelling it ends it
    cancel = second.cancel_goal_async()
    assert wait_for(cancel.done)
    assert result_of(second).status == STATUS_CANCELED
    assert env.planner.diagnostic_values()['replans'] == 0
