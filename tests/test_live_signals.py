"""``stagetrack serve`` stops on a signal whichever of its threads receives it."""

import signal
import threading
import time

import pytest

from stagetrack.cli.live import wait_for_stop


def test_a_signal_received_by_another_thread_ends_the_wait():
    # Zenoh's threads do not block SIGTERM, so the kernel may hand it to one of them; CPython then
    # runs the handler only when the main thread runs Python again.
    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signal handlers can only be installed from the main thread")
    stop = threading.Event()
    previous = signal.signal(signal.SIGUSR1, lambda *_: stop.set())

    def signal_this_thread():
        time.sleep(0.2)
        signal.pthread_kill(threading.get_ident(), signal.SIGUSR1)

    sender = threading.Thread(target=signal_this_thread)
    try:
        start = time.monotonic()
        sender.start()
        wait_for_stop(stop, duration=10.0)
        elapsed = time.monotonic() - start
    finally:
        sender.join()
        signal.signal(signal.SIGUSR1, previous)
    assert stop.is_set() and elapsed < 2.0


def test_the_wait_ends_after_its_duration():
    start = time.monotonic()
    wait_for_stop(threading.Event(), duration=0.3)
    assert 0.3 <= time.monotonic() - start < 1.5
