"""service_call over real DDS: a request is sent again until answered, an answer to any
copy counts, and with no server the wait ends at its bound."""
import os
import threading
import time

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import pytest  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import MultiThreadedExecutor  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from contibot_common.service_call import PendingCall, call  # noqa: E402


@pytest.fixture
def graph():
    """A server and a client node on a private context, spun by a thread."""
    context = rclpy.Context()
    rclpy.init(context=context)
    server = rclpy.create_node("service_call_server", context=context, enable_rosout=False)
    client_node = rclpy.create_node("service_call_client", context=context, enable_rosout=False)
    executor = MultiThreadedExecutor(num_threads=2, context=context)
    executor.add_node(server)
    executor.add_node(client_node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    try:
        yield server, client_node
    finally:
        executor.shutdown(timeout_sec=2.0)
        thread.join(timeout=5.0)
        server.destroy_node()
        client_node.destroy_node()
        rclpy.shutdown(context=context)


def test_a_slow_first_answer_is_asked_again_and_any_answer_counts(graph):
    server, client_node = graph
    requests = []

    def serve(request, response):
        requests.append(time.monotonic())
        if len(requests) == 1:
            time.sleep(0.8)         # the first answer comes late, as a lost one never does
        response.success, response.message = True, f"answer {len(requests)}"
        return response

    name = f"/service_call_test_{os.getpid()}"
    server.create_service(Trigger, name, serve)
    client = client_node.create_client(Trigger, name)
    assert client.wait_for_service(timeout_sec=10.0)
    pending = PendingCall(client, Trigger.Request(), resend=0.2)
    deadline = time.monotonic() + 10.0
    while not pending.poll():
        assert time.monotonic() < deadline, "no answer in 10 s"
        time.sleep(0.02)
    assert pending.answer.success and pending.answer.message == "answer 1", pending.answer.message
    assert pending.copies >= 3, f"sent {pending.copies} time(s) in the 0.8 s it was unanswered"
    assert pending.futures == []             # the copies still pending are forgotten
    answer = call(client, Trigger.Request(), 10.0, time.sleep)     # answered at once now
    assert answer is not None and answer.success


def test_no_server_ends_at_the_bound(graph):
    _, client_node = graph
    client = client_node.create_client(Trigger, f"/service_call_nobody_{os.getpid()}")
    t0 = time.monotonic()
    assert call(client, Trigger.Request(), 0.5, time.sleep) is None
    assert 0.45 <= time.monotonic() - t0 < 3.0
    pending = PendingCall(client, Trigger.Request())
    assert not pending.poll() and pending.futures == []      # nothing sent to no server
