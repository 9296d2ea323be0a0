"""Field paths into ROS messages: checked against a message type once, read from every message after.

A path is dot-separated field names, each optionally indexed:

- ``linear_acceleration.x``: a nested field;
- ``data[0]``: element 0 of an array field;
- ``position[cart]``: a name-indexed array, as joint_state_broadcaster publishes ``sensor_msgs/JointState``:
  ``msg.position[msg.name.index("cart")]`` (the names are the sibling field ``name``).

Transforms (``TRANSFORMS``) turn the field a path ends at into one number:

| transform | field | value |
|---|---|---|
| (none) | a number | the number |
| ``yaw`` | ``geometry_msgs/Quaternion`` | atan2(2(wz + xy), 1 − 2(y² + z²)) (rad) |
| ``cos_yaw``, ``sin_yaw`` | ``geometry_msgs/Quaternion`` | cos, sin of that yaw |
| ``unit_x``, ``unit_y`` | a message with numbers ``x``, ``y`` (``Vector3``, ``Point``) | x/‖(x, y)‖, y/‖(x, y)‖ (the unit vector of the 2-D field; 0/0 is NaN) |
| ``norm_xy`` | as ``unit_x`` | ‖(x, y)‖ |
"""
from __future__ import annotations

import importlib
import math
import re
from dataclasses import dataclass
from typing import Callable

NUMERIC = {"double", "float", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64",
           "octet", "byte"}
NAMES_FIELD = "name"  # the sibling field that names the entries of a name-indexed array (JointState)
_SEGMENT = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[([A-Za-z0-9_.\-/]+)\])?$")
_ARRAY = re.compile(r"^(?:sequence<(.+?)(?:, ?\d+)?>|(.+?)\[(\d+)\])$")


class FieldError(ValueError):
    """A message type or field path that does not exist, or a transform that does not fit its field."""


def message_class(name: str):
    """The Python class of ``pkg/Type`` or ``pkg/msg/Type``; FieldError when no such message is installed."""
    parts = name.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        parts = [parts[0], parts[2]]
    if len(parts) != 2 or not all(parts):
        raise FieldError(f"a message type is pkg/Type (e.g. sensor_msgs/Imu), got {name!r}")
    try:
        module = importlib.import_module(f"{parts[0]}.msg")
    except ImportError:
        raise FieldError(f"unknown message type {name!r}: no message package {parts[0]!r} is installed") from None
    cls = getattr(module, parts[1], None)
    if cls is None or not hasattr(cls, "get_fields_and_field_types"):
        raise FieldError(f"unknown message type {name!r}: {parts[0]} has no message {parts[1]!r}")
    return cls


def type_name(cls) -> str:
    """``pkg/Type`` of a message class."""
    return f"{cls.__module__.split('.')[0]}/{cls.__name__}"


def _element(field_type: str):
    """(element type, is array) of a rosidl field type string."""
    match = _ARRAY.match(field_type)
    if match is None:
        return field_type, False
    return (match.group(1) or match.group(2)), True


@dataclass(frozen=True)
class _Step:
    field: str
    index: object = None  # None, an int, or a name looked up in the sibling NAMES_FIELD


def _compile(cls, path: str) -> tuple[tuple[_Step, ...], str]:
    """The steps of ``path`` in messages of ``cls`` and the type of the field it ends at (FieldError if none)."""
    steps, current = [], cls
    segments = path.split(".")
    for i, segment in enumerate(segments):
        match = _SEGMENT.match(segment)
        if match is None:
            raise FieldError(f"{path!r}: {segment!r} is not a field name, name[index] or name[joint]")
        field, index = match.groups()
        if current is None:
            raise FieldError(f"{path!r}: {segments[i - 1]!r} is a {leaf}, it has no field {field!r}")
        fields = current.get_fields_and_field_types()
        if field not in fields:
            raise FieldError(f"{path!r}: {type_name(current)} has no field {field!r} (it has {', '.join(fields)})")
        leaf, is_array = _element(fields[field])
        if index is not None:
            if not is_array:
                raise FieldError(f"{path!r}: {type_name(current)}.{field} is a {leaf}, not an array")
            if index.isdigit():
                index = int(index)
            elif _element(fields.get(NAMES_FIELD, ""))[0] not in ("string", "wstring"):
                raise FieldError(f"{path!r}: {field}[{index}] is name-indexed, but {type_name(current)} has no "
                                 f"{NAMES_FIELD!r} array of names")
        elif is_array:
            raise FieldError(f"{path!r}: {type_name(current)}.{field} is an array: index it, {field}[0] or "
                             f"{field}[name]")
        steps.append(_Step(field, index))
        current = message_class(leaf) if "/" in leaf else None
    return tuple(steps), leaf


def _reader(steps: tuple[_Step, ...]) -> Callable:
    def read(msg):
        for step in steps:
            owner, msg = msg, getattr(msg, step.field)
            if isinstance(step.index, int):
                msg = msg[step.index]
            elif step.index is not None:
                msg = msg[list(getattr(owner, NAMES_FIELD)).index(step.index)]
        return msg
    return read


def _yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _unit(v, axis: str) -> float:
    norm = math.hypot(v.x, v.y)
    return getattr(v, axis) / norm if norm > 0 else math.nan


TRANSFORMS: dict[str, tuple[Callable, str]] = {  # name -> (function of the field, what the field must be)
    "yaw": (_yaw, "geometry_msgs/Quaternion"),
    "cos_yaw": (lambda q: math.cos(_yaw(q)), "geometry_msgs/Quaternion"),
    "sin_yaw": (lambda q: math.sin(_yaw(q)), "geometry_msgs/Quaternion"),
    "unit_x": (lambda v: _unit(v, "x"), "xy"),
    "unit_y": (lambda v: _unit(v, "y"), "xy"),
    "norm_xy": (lambda v: math.hypot(v.x, v.y), "xy"),
}


def number_reader(cls, path: str, transform: str | None = None) -> Callable[[object], float]:
    """``read(msg) -> float``: the number at ``path`` of a ``cls`` message, through ``transform`` if given.

    Raises FieldError at once for a path ``cls`` does not have, or a field the transform cannot take; the reader
    itself raises ValueError (an absent joint name) or IndexError (a short array) on a message lacking the entry.
    """
    steps, leaf = _compile(cls, path)
    read = _reader(steps)
    if transform is None:
        if leaf not in NUMERIC:
            raise FieldError(f"{path!r} is a {leaf}, not a number: name one of its fields, or a transform "
                             f"({', '.join(TRANSFORMS)})")
        return lambda msg: float(read(msg))
    if transform not in TRANSFORMS:
        raise FieldError(f"unknown transform {transform!r}; the transforms are {', '.join(TRANSFORMS)}")
    function, wanted = TRANSFORMS[transform]
    if wanted == "xy":
        fields = message_class(leaf).get_fields_and_field_types() if "/" in leaf else {}
        if not (fields.get("x") in NUMERIC and fields.get("y") in NUMERIC):
            raise FieldError(f"transform {transform} needs a field with numbers x and y, {path!r} is a {leaf}")
    elif leaf != wanted:
        raise FieldError(f"transform {transform} needs a {wanted}, {path!r} is a {leaf}")
    return lambda msg: float(function(read(msg)))


def field_writer(cls, path: str) -> Callable[[object, float], None]:
    """``write(msg, value)``: set the number at ``path`` (a nested field, or an element of a fixed or
    pre-sized array) of a ``cls`` message; FieldError as for ``number_reader``."""
    steps, leaf = _compile(cls, path)
    if leaf not in NUMERIC:
        raise FieldError(f"{path!r} is a {leaf}, not a number")
    if any(isinstance(step.index, str) for step in steps):
        raise FieldError(f"{path!r}: a command field cannot be name-indexed")
    *outer, last = steps
    owner = _reader(tuple(outer))

    def write(msg, value: float) -> None:
        target = owner(msg)
        if last.index is None:
            setattr(target, last.field, value)
        else:
            getattr(target, last.field)[last.index] = value
    return write


def has_stamp(cls) -> bool:
    """Whether ``cls`` messages carry ``header.stamp``."""
    return cls.get_fields_and_field_types().get("header") == "std_msgs/Header"
