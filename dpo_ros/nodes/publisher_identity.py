"""Messages of one topic together with the node that published each, for refusing commands from anyone else.

rclpy (Jazzy) hands a subscription callback no publisher GID (its MessageInfo
has timestamps and sequence numbers only) and its events executor no message
info at all (and supports no guard conditions to hand work to it). rcl has
the GID, so a second, hidden reader of the topic is taken through rcl's C API
(ctypes ``rcl_take_serialized_message``, which returns each message with the
GID of the writer that sent it); the graph (``get_publishers_info_by_topic``)
names the node behind a GID. The hidden reader is kept out of rclpy's
bookkeeping so no executor takes its messages first. An ordinary raw
subscription of the same topic is the doorbell: its callback, on the node's
executor, drains the hidden reader; a timer drains it too, in case the
doorbell rang before the hidden reader had the message (every 2 ms: in lockstep
no later message rings the doorbell again, so this period is the step's delay).
"""
from __future__ import annotations

import ctypes
import time
from pathlib import Path
from typing import Callable, Optional

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.qos import HistoryPolicy, QoSProfile
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.serialization import deserialize_message
from rclpy.type_support import check_is_valid_msg_type

from .wire_guard import Undecodable

GID_SIZE = 16  # RMW_GID_STORAGE_SIZE in Jazzy
RCL_RET_OK = 0
UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"  # rmw's name for an endpoint whose node it has not heard of yet


class _Gid(ctypes.Structure):
    _fields_ = [("implementation_identifier", ctypes.c_char_p), ("data", ctypes.c_uint8 * GID_SIZE)]


class _MessageInfo(ctypes.Structure):  # rmw_message_info_t
    _fields_ = [("source_timestamp", ctypes.c_int64), ("received_timestamp", ctypes.c_int64),
                ("publication_sequence_number", ctypes.c_uint64), ("reception_sequence_number", ctypes.c_uint64),
                ("publisher_gid", _Gid), ("from_intra_process", ctypes.c_bool)]


class _Allocator(ctypes.Structure):  # rcutils_allocator_t
    _fields_ = [("allocate", ctypes.c_void_p), ("deallocate", ctypes.c_void_p), ("reallocate", ctypes.c_void_p),
                ("zero_allocate", ctypes.c_void_p), ("state", ctypes.c_void_p)]


class _Bytes(ctypes.Structure):  # rcutils_uint8_array_t = rmw_serialized_message_t
    _fields_ = [("buffer", ctypes.POINTER(ctypes.c_uint8)), ("buffer_length", ctypes.c_size_t),
                ("buffer_capacity", ctypes.c_size_t), ("allocator", _Allocator)]


DRAIN_PERIOD_S = 0.002  # the fallback: the doorbell may ring before the hidden reader has the message
IDENTIFY_WITHIN_S = 10.0  # how long a message waits for the graph to name its publisher before it goes as None


def _libraries():
    lib = Path(rclpy.__file__).resolve().parents[2]  # site-packages/../ holds the ROS shared libraries
    candidates = [lib / "librcl.so", lib.parent / "librcl.so"]
    rcl = ctypes.CDLL(str(next((p for p in candidates if p.exists()), "librcl.so")))
    rcutils = ctypes.CDLL(str(Path(rcl._name).with_name("librcutils.so")))
    rcl.rcl_take_serialized_message.argtypes = [ctypes.c_void_p, ctypes.POINTER(_Bytes),
                                                ctypes.POINTER(_MessageInfo), ctypes.c_void_p]
    rcutils.rcutils_get_default_allocator.restype = _Allocator
    rcutils.rcutils_uint8_array_init.argtypes = [ctypes.POINTER(_Bytes), ctypes.c_size_t,
                                                 ctypes.POINTER(_Allocator)]
    rcutils.rcutils_uint8_array_fini.argtypes = [ctypes.POINTER(_Bytes)]
    return rcl, rcutils


class IdentifiedSubscription:
    """``callback(msg, publisher_node)`` for every message on ``topic``; ``publisher_node`` is the fully
    qualified name of the node whose publisher sent it, or None while the graph does not name it yet; ``msg`` is
    an ``Undecodable`` for bytes that do not deserialize (``wire_guard.Refusals.guarded`` refuses it)."""

    def __init__(self, node, msg_type, topic: str, qos, callback: Callable[[object, Optional[str]], None],
                 drain_period_s: float = DRAIN_PERIOD_S) -> None:
        self.node, self.msg_type, self.callback = node, msg_type, callback
        self.rcl, rcutils = _libraries()
        check_is_valid_msg_type(msg_type)  # also loads its type support, as create_subscription does
        # KEEP_ALL: on an unkeyed topic every writer shares the reader's history, so with KEEP_LAST a flood
        # from any node would evict the legitimate message of the step and stall lockstep.
        reader_qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=qos.reliability,
                                durability=qos.durability)
        self.handle = _rclpy.Subscription(node.handle, msg_type, topic, reader_qos.get_c_qos_profile())
        self.topic = self.handle.get_topic_name()
        self.names: dict[bytes, str] = {}
        self.waiting: list[tuple[float, object, bytes]] = []  # (deadline, msg, gid), in arrival order
        self.buffer = _Bytes()
        allocator = rcutils.rcutils_get_default_allocator()
        if rcutils.rcutils_uint8_array_init(ctypes.byref(self.buffer), 256, ctypes.byref(allocator)) != RCL_RET_OK:
            raise MemoryError("rcutils_uint8_array_init failed")
        self._fini = rcutils.rcutils_uint8_array_fini
        self.info = _MessageInfo()
        self.closed = False
        self.doorbell = node.create_subscription(msg_type, topic, lambda data: self._drain(), qos, raw=True)
        # On the steady clock: a node with use_sim_time would otherwise drain only when /clock moves, and a
        # lockstep simulator holding for the learner moves no clock (the learner missed a segment's last message).
        self.timer = node.create_timer(drain_period_s, self._drain, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _drain(self) -> None:
        if self.closed:  # the events executor can still run a timer or doorbell event queued before destroy()
            return
        with self.handle:
            while self.rcl.rcl_take_serialized_message(self.handle.pointer, ctypes.byref(self.buffer),
                                                       ctypes.byref(self.info), None) == RCL_RET_OK:
                data = ctypes.string_at(self.buffer.buffer, self.buffer.buffer_length)
                gid = bytes(self.info.publisher_gid.data)
                try:
                    msg = deserialize_message(data, self.msg_type)
                except Exception as err:  # noqa: BLE001 - rclpy raises a bare RuntimeError; the node must stay up
                    msg = Undecodable(f"does not deserialize as {self.msg_type.__name__}: {err}")
                self.waiting.append((time.monotonic() + IDENTIFY_WITHIN_S, msg, gid))
        # In arrival order: a message whose publisher the graph does not name yet (a node that just started)
        # holds back the ones behind it until it is named or its deadline passes.
        while self.waiting:
            deadline, msg, gid = self.waiting[0]
            name = self._node_of(gid)
            if name is None and time.monotonic() < deadline:
                return
            self.waiting.pop(0)
            self.callback(msg, name)

    def _node_of(self, gid: bytes) -> Optional[str]:
        if gid not in self.names:
            for endpoint in self.node.get_publishers_info_by_topic(self.topic):
                if endpoint.node_name != UNKNOWN_NODE:
                    name = f"{endpoint.node_namespace.rstrip('/')}/{endpoint.node_name}"
                    self.names[bytes(endpoint.endpoint_gid)[:GID_SIZE]] = name
        return self.names.get(gid)

    def destroy(self) -> None:
        self.closed = True
        self.node.destroy_subscription(self.doorbell)
        self.node.destroy_timer(self.timer)
        self.handle.destroy_when_not_in_use()
        self._fini(ctypes.byref(self.buffer))
