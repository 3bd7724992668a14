"""Live tracking for robot cells: the service (:mod:`~stagetrack.live.service`), its message schema,
replay of recorded trials, the web dashboard and the ROS 2 adapter. Needs the ``live`` extra."""
