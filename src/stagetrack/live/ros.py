"""The ROS 2 adapter: every published state also on ``/<station>/assembly_state`` (std_msgs/String with the JSON).

The topics are transient-local with a history of one, so a robot that subscribes late (with a
transient-local subscription) receives the station's latest state at once. Needs the ``ros``
extra (the unofficial ``ros-rclpy`` wheels for CPython 3.11 on x86-64); the node uses its own
rclpy context, so it lives beside any other ROS 2 code of the process.
"""

from __future__ import annotations

import threading

from stagetrack.errors import DataError
from stagetrack.live.schema import StateMessage

TOPIC = "/{station}/assembly_state"


def state_qos():
    """Reliable, transient local, keep last 1: a late subscriber gets the latest state."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


class RosBridge:
    """A ROS 2 node (``node_name``) with one state publisher per station."""

    def __init__(self, stations: list[str], node_name: str = "stagetrack") -> None:
        try:
            import rclpy
            from std_msgs.msg import String
        except ImportError as error:
            raise DataError(f"--ros needs the ros extra (pip install 'stagetrack[ros]'): {error}") from error
        self._rclpy, self._String = rclpy, String
        self._context = rclpy.Context()
        rclpy.init(context=self._context)
        self._node = rclpy.create_node(node_name, context=self._context)
        self._publishers = {s: self._node.create_publisher(String, TOPIC.format(station=s), state_qos()) for s in stations}
        self._lock = threading.Lock()

    def publish(self, state: StateMessage) -> None:
        """Publish one state message on its station's topic."""
        message = self._String(data=state.model_dump_json())
        with self._lock:
            self._publishers[state.station].publish(message)

    def close(self) -> None:
        """Destroy the node and shut its context down."""
        with self._lock:
            self._node.destroy_node()
            self._rclpy.shutdown(context=self._context)
