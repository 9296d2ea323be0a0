"""A client's view of a dpo_ros graph from outside it: one rclpy node in a private context on a given domain.

Used by ``bringup`` (lifecycle manager, name check), ``ctl`` and the tests. The
context is separate from any other in the process and installs no signal
handlers, so Ctrl-C reaches the caller as KeyboardInterrupt while the session
can still take nodes down.
"""
from __future__ import annotations

import os
import time
from contextlib import contextmanager


RESEND_AFTER_S = 5.0  # an unanswered request is sent again after this long


class NodeMissing(RuntimeError):
    """A service of a node that is not on the domain (or did not answer in time)."""


class Session:
    def __init__(self, node, executor, domain_id: int, call_timeout: float) -> None:
        self.node, self.executor, self.domain_id, self.call_timeout = node, executor, domain_id, call_timeout
        self._clients = {}

    def spin_until(self, predicate, timeout: float = 20.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return predicate()

    def call(self, srv_type, service: str, request, timeout: float | None = None):
        """The response of ``service``; NodeMissing if it is not offered or does not answer within ``timeout``."""
        timeout = self.call_timeout if timeout is None else timeout
        client = self._client(srv_type, service)
        if not self.spin_until(client.service_is_ready, timeout):
            raise NodeMissing(f"{service} is not offered on ROS domain {self.domain_id} (is the node running?)")
        # A request sent the moment the service looks ready can lose its response (the server's response writer
        # has not matched this client's reader yet, a known middleware race): ask again until the deadline.
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            future = client.call_async(request)
            if self.spin_until(future.done, min(RESEND_AFTER_S, deadline - time.monotonic())):
                return future.result()
            client.remove_pending_request(future)
        raise NodeMissing(f"{service} did not answer within {timeout:g} s")

    def offered(self, srv_type, service: str, timeout: float, alive=lambda: True) -> bool:
        """Whether ``service`` is offered within ``timeout``, looking only while ``alive()`` (its process lives)."""
        client = self._client(srv_type, service)
        self.spin_until(lambda: client.service_is_ready() or not alive(), timeout)
        return client.service_is_ready()

    def _client(self, srv_type, service: str):
        if service not in self._clients:
            self._clients[service] = self.node.create_client(srv_type, service)
        return self._clients[service]

    def node_names(self, settle: float) -> set[str]:
        """Fully qualified names of the other nodes seen on the domain after ``settle`` seconds of discovery."""
        self.spin_until(lambda: False, settle)
        own = self.node.get_fully_qualified_name()
        return {f"{ns.rstrip('/')}/{name}" for name, ns in self.node.get_node_names_and_namespaces()} - {own}


@contextmanager
def session(domain_id: int, name: str, call_timeout: float = 20.0):
    """A Session on ``domain_id``, loopback discovery only (like every node bringup starts)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # read by rcl at init
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(name, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        yield Session(node, executor, domain_id, call_timeout)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
