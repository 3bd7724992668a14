"""The ROS 2 adapter: a robot that subscribes late still gets each station's latest state (transient local)."""

import json
import random
import time

import pytest

from livetools import client, endpoint, network, observation_publisher, wait_until, zenoh
from stagetrack.datasets.synthetic import builtin_profiles, synthetic_trials
from stagetrack.durations import fit_durations
from stagetrack.live.config import ServeConfig
from stagetrack.live.schema import parse_state
from stagetrack.live.service import Service
from stagetrack.trackers import make_tracker

pytestmark = pytest.mark.live

try:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String
except ImportError as error:  # the wheels exist for CPython 3.11 on x86-64 only
    pytest.skip(f"the ros extra (ros-rclpy wheels) does not import here: {error}", allow_module_level=True)


@pytest.fixture
def private_ros_domain(monkeypatch):
    """A ROS domain of its own on this host only, so that parallel tests and other machines never meet."""
    monkeypatch.setenv("ROS_DOMAIN_ID", str(random.randint(1, 100)))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_LOCALHOST_ONLY", "1")


def test_a_late_ros_subscriber_gets_the_latest_state(private_ros_domain):
    from stagetrack.live.ros import state_qos

    trials = synthetic_trials(builtin_profiles()["lack_side_table"], 5, seed=2)
    fitted = fit_durations(trials[0].task, trials)
    where = endpoint()
    config = ServeConfig.model_validate({"stations": [{"name": "cell_1"}, {"name": "cell_2"}], "ros": True,
                                         "zenoh": network(listen=[where]), "rate_hz": 0.2})
    ids = trials[0].task.action_ids
    with Service(config, {s: make_tracker("baseline", fitted) for s in ("cell_1", "cell_2")}) as service, client(where) as session:
        published = []
        service.listeners.append(published.append)
        publisher = observation_publisher(session, "cell_1", congestion_control=zenoh.CongestionControl.BLOCK)
        for frame, action in enumerate(trials[0].ideal_actions[:400]):
            publisher.put(json.dumps({"timestamp": time.time(), "frame": frame, "action": ids[action]}))
        wait_until(lambda: service.stats()["stations"]["cell_1"].get("processed") == 400, what="every frame")
        latest = [s for s in published if s.station == "cell_1"][-1]
        context = rclpy.Context()
        rclpy.init(context=context)
        try:
            node = rclpy.create_node("robot", context=context)
            received = []
            node.create_subscription(String, "/cell_1/assembly_state", lambda m: received.append(m.data), state_qos())
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            deadline = time.monotonic() + 10
            while not received and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.1)
            executor.shutdown()
            node.destroy_node()
        finally:
            rclpy.shutdown(context=context)
    assert received, "the late subscriber got no state"
    assert parse_state(received[-1].encode(), "/cell_1/assembly_state") == latest
    assert latest.step == make_tracker("baseline", fitted).predict(trials[0].ideal_actions[:400])[-1]
