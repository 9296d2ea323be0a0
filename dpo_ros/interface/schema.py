"""The robot interface file: its dataclasses, and the loader that validates every key before any node starts.

Schema and a worked example: docs/robots.md. An error names the file, the key (``observations[3].field``) and what
was expected; unknown keys are errors too, so a misspelt key is not silently a default.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Optional

import numpy as np
import yaml

from .fields import FieldError, field_writer, has_stamp, message_class, number_reader

ACTION_TYPES = ("geometry_msgs/TwistStamped", "geometry_msgs/Twist", "std_msgs/Float64MultiArray")
ALIGNMENTS = ("exact", "as_of")
QOS_NAMES = ("stream", "history", "latched", "sensor_data")
STREAMS = {"observations": "stream", "actions": "stream", "reward": "history"}  # stream -> default QoS
REWARD_FUNCTIONS = ("negative_quadratic", "saturated_quadratic")  # reward_function.py


class InterfaceError(ValueError):
    """A robot interface file that cannot drive the nodes: names the file, the key and what was expected."""

    def __init__(self, path, key: str, expected: str, got: Any = None, detail: str = "") -> None:
        self.path, self.key = Path(path), key
        text = f"{path}: {key}: expected {expected}"
        text += f", got {got!r}" if got is not None or not detail else ""
        super().__init__(text + (f" ({detail})" if detail else ""))


@dataclass(frozen=True)
class Feature:
    """One observation (one column of θ): ``transform(msg.<field>) * scale + offset`` of a ``topic`` message."""
    name: str
    topic: str
    type: str
    field: str
    low: float
    high: float
    transform: Optional[str] = None
    scale: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class ActionField:
    """One action (one row of θ): the policy's output in [low, high], written as ``action * scale`` to ``field``."""
    name: str
    field: str
    low: float
    high: float
    scale: float = 1.0


@dataclass(frozen=True)
class Actions:
    topic: str
    type: str
    fields: tuple[ActionField, ...]
    frame_id: str = ""  # stamped types only
    executed: Optional[str] = None  # a simulator's record of each command it executed (audit --bag)


@dataclass(frozen=True)
class Reward:
    """A topic and field (``episode_field``/``step_field``: the simulator's episode bookkeeping), a function of
    the features the learner computes (``reward_function.py``: ``negative_quadratic`` −Σ w_i (s_i − target_i)²,
    ``saturated_quadratic`` −min(cap, Σ (s_i / scale_i)²), over the observation that ends the step), or both: a
    simulator's reward topic and the function it computes, the learner's reward model (``dpo.rewards: model``).
    Per-feature tuples follow the observations' order; a 0 weight or scale leaves the feature out."""
    topic: Optional[str] = None
    type: Optional[str] = None
    field: Optional[str] = None
    episode_field: Optional[str] = None
    step_field: Optional[str] = None
    function: Optional[str] = None
    weights: tuple[float, ...] = ()
    targets: tuple[float, ...] = ()
    scales: tuple[float, ...] = ()
    cap: float = 1.0


@dataclass(frozen=True)
class Timing:
    control_period_ns: int
    alignment: str  # exact: every topic carries the step's stamp (lockstep); as_of: the latest, not stale
    trigger: Optional[str] = None  # as_of: the topic whose message starts a control step
    staleness_ns: dict = field(default_factory=dict)  # as_of: topic -> oldest allowed age at the trigger
    qos: dict = field(default_factory=lambda: dict(STREAMS))  # stream -> QOS_NAMES entry


@dataclass(frozen=True)
class Episodes:
    reset: Optional[str] = None  # Trigger service starting the next episode (simulation); None: continuous
    proceed: Optional[str] = None  # Trigger service releasing a held continuous segment
    holding: Optional[str] = None  # std_msgs/Header announcements of a simulator holding for the learner


@dataclass(frozen=True)
class Fault:
    """A simulator's run-time fault parameter (``ctl fault VALUE`` sets it)."""
    node: str
    parameter: str
    unit: str = ""


@dataclass(frozen=True)
class RobotInterface:
    path: Path
    robot: str
    observations: tuple[Feature, ...]
    actions: Actions
    reward: Reward
    timing: Timing
    episodes: Episodes
    publishers: dict  # topic -> tuple of node names allowed to publish on it
    factory_theta: Optional[np.ndarray] = None
    fault: Optional[Fault] = None

    @property
    def observation_dim(self) -> int:
        return len(self.observations)

    @property
    def action_dim(self) -> int:
        return len(self.actions.fields)

    @property
    def theta_shape(self) -> tuple[int, int]:
        return self.action_dim, self.observation_dim

    @property
    def observation_topics(self) -> tuple[str, ...]:
        """The topics the observation is joined from, in the order their first feature is declared."""
        return tuple(dict.fromkeys(f.topic for f in self.observations))

    def topic_type(self, topic: str) -> str:
        return next(f.type for f in self.observations if f.topic == topic)

    @property
    def action_low(self) -> np.ndarray:
        return np.array([a.low for a in self.actions.fields], np.float64)

    @property
    def action_high(self) -> np.ndarray:
        return np.array([a.high for a in self.actions.fields], np.float64)

    @property
    def observation_low(self) -> np.ndarray:
        return np.array([f.low for f in self.observations], np.float64)

    @property
    def observation_high(self) -> np.ndarray:
        return np.array([f.high for f in self.observations], np.float64)

    def check_theta(self, theta, source: str, key: str = "policy") -> np.ndarray:
        """θ as an (actions × observations) array, or an InterfaceError naming ``source`` and ``key``."""
        array = np.asarray(theta, np.float64)
        if array.size == self.observation_dim * self.action_dim and array.ndim == 1:
            array = array.reshape(self.theta_shape)
        if array.shape != self.theta_shape:
            raise InterfaceError(self.path, key, f"θ of shape {self.theta_shape} ({self.action_dim} actions × "
                                 f"{self.observation_dim} observations)", detail=f"{source} has shape {array.shape}")
        return array


class _Section:
    """A mapping of the file at ``key``, read key by key; whatever is left unread at ``done`` is an unknown key."""

    def __init__(self, path: Path, key: str, data: Any) -> None:
        if not isinstance(data, dict):
            raise InterfaceError(path, key or "(top level)", "a mapping", data)
        self.path, self.key, self.data, self.read = path, key, data, set()

    def at(self, name: str) -> str:
        return f"{self.key}.{name}" if self.key else name

    def get(self, name: str, kind: str, default: Any = ..., choices: tuple = ()) -> Any:
        self.read.add(name)
        if name not in self.data or self.data[name] is None and default is None:
            if default is ...:
                raise InterfaceError(self.path, self.at(name), f"a {kind}" + (
                    f" (one of {', '.join(choices)})" if choices else ""), detail="missing")
            return default
        value = self.data[name]
        ok = {"name": lambda v: isinstance(v, str) and v != "",
              "number": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v),
              "positive number": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0
              and np.isfinite(v),
              "list": lambda v: isinstance(v, list) and len(v) > 0,
              "mapping": lambda v: isinstance(v, dict)}[kind]
        if not ok(value) or choices and value not in choices:
            raise InterfaceError(self.path, self.at(name), f"a {kind}" + (
                f" (one of {', '.join(choices)})" if choices else ""), value)
        return value

    def section(self, name: str, default: Any = ...) -> "_Section":
        return _Section(self.path, self.at(name), self.get(name, "mapping", default))

    def done(self) -> None:
        unknown = sorted(set(self.data) - self.read)
        if unknown:
            raise InterfaceError(self.path, self.at(unknown[0]), f"one of the keys {', '.join(sorted(self.read))}",
                                 detail="unknown key")


def _message(path: Path, key: str, name: str):
    try:
        return message_class(name)
    except FieldError as err:
        raise InterfaceError(path, key, "an installed ROS message type", name, str(err)) from None


def _bounds(s: _Section) -> tuple[float, float]:
    low, high = float(s.get("low", "number")), float(s.get("high", "number"))
    if not low < high:
        raise InterfaceError(s.path, s.at("high"), f"a number above low ({low})", high)
    return low, high


def _feature(s: _Section) -> Feature:
    msg_type = s.get("type", "name")
    cls = _message(s.path, s.at("type"), msg_type)
    transform = s.get("transform", "name", None)
    try:
        number_reader(cls, s.get("field", "name"), transform)
    except FieldError as err:
        raise InterfaceError(s.path, s.at("field"), f"a numeric field of {msg_type}", s.data["field"],
                             str(err)) from None
    low, high = _bounds(s)
    feature = Feature(name=s.get("name", "name"), topic=s.get("topic", "name"), type=msg_type, field=s.data["field"],
                      low=low, high=high, transform=transform, scale=float(s.get("scale", "number", 1.0)),
                      offset=float(s.get("offset", "number", 0.0)))
    s.done()
    return feature


def _actions(s: _Section) -> Actions:
    msg_type = s.get("type", "name", "geometry_msgs/TwistStamped", ACTION_TYPES)
    cls = _message(s.path, s.at("type"), msg_type)
    entries = []
    for i, item in enumerate(s.get("fields", "list")):
        a = _Section(s.path, f"{s.at('fields')}[{i}]", item)
        if "low" not in item or "high" not in item:
            raise InterfaceError(s.path, a.at("low" if "low" not in item else "high"),
                                 "the action's bounds low and high (numbers)", detail="missing")
        if msg_type != "std_msgs/Float64MultiArray":
            try:
                field_writer(cls, a.get("field", "name"))
            except FieldError as err:
                raise InterfaceError(s.path, a.at("field"), f"a numeric field of {msg_type}", item.get("field"),
                                     str(err)) from None
            name_field = a.data["field"]
        else:
            name_field = a.get("field", "name")
            if not (name_field.startswith("data[") and name_field.endswith("]") and name_field[5:-1].isdigit()):
                raise InterfaceError(s.path, a.at("field"), "data[i] of the Float64MultiArray", name_field)
        low, high = _bounds(a)
        entries.append(ActionField(name=a.get("name", "name"), field=name_field, low=low, high=high,
                                   scale=float(a.get("scale", "positive number", 1.0))))
        a.done()
    frame_id = s.get("frame_id", "name", "")
    if frame_id and not has_stamp(cls):
        raise InterfaceError(s.path, s.at("frame_id"), f"no frame_id: {msg_type} has no header", frame_id)
    if msg_type == "std_msgs/Float64MultiArray":
        indices = sorted(int(e.field[5:-1]) for e in entries)
        if indices != list(range(len(entries))):
            raise InterfaceError(s.path, s.at("fields"), f"data[0] … data[{len(entries) - 1}], each once",
                                 [e.field for e in entries])
    actions = Actions(topic=s.get("topic", "name"), type=msg_type, fields=tuple(entries), frame_id=frame_id,
                      executed=s.get("executed", "name", None))
    s.done()
    return actions


# the keys each declared function reads besides ``function``: (key, per-feature value kind or None for one number)
FUNCTION_KEYS = {"negative_quadratic": (("weights", "number"), ("targets", "number")),
                 "saturated_quadratic": (("scales", "positive number"), ("cap", None))}


def _per_feature(s: _Section, key: str, kind: str, names: list[str], required: bool) -> tuple[float, ...]:
    """A mapping of feature names to numbers as one value per feature (0 for those it leaves out)."""
    given = s.section(key, ... if required else {})
    for name in given.data:
        if name not in names:
            raise InterfaceError(s.path, given.at(name), f"an observation name ({', '.join(names)})", name)
    values = tuple(float(given.get(n, kind, 0.0)) for n in names)
    given.done()
    return values


def _reward_function(s: _Section, features: tuple[Feature, ...]) -> dict:
    function = s.get("function", "name", choices=REWARD_FUNCTIONS)
    names = [f.name for f in features]
    values = {"function": function}
    for key, kind in FUNCTION_KEYS[function]:
        if kind is None:
            values[key] = float(s.get(key, "positive number", 1.0))
        else:
            values[key] = _per_feature(s, key, kind, names, required=key != "targets")
    return values  # another function's key stays unread: the section's unknown key


def _reward(s: _Section, features: tuple[Feature, ...]) -> Reward:
    declared = _reward_function(s, features) if "function" in s.data else {}
    if declared and not {"topic", "type", "field"} & set(s.data):
        s.done()
        return Reward(**declared)
    msg_type = s.get("type", "name")
    cls = _message(s.path, s.at("type"), msg_type)
    paths = {}
    for name, required in (("field", True), ("episode_field", False), ("step_field", False)):
        value = s.get(name, "name", ... if required else None)
        if value is not None:
            try:
                number_reader(cls, value)
            except FieldError as err:
                raise InterfaceError(s.path, s.at(name), f"a numeric field of {msg_type}", value, str(err)) from None
        paths[name] = value
    reward = Reward(topic=s.get("topic", "name"), type=msg_type, **paths, **declared)
    s.done()
    return reward


def _timing(s: _Section, topics: tuple[str, ...], types: dict) -> Timing:
    period = s.get("control_period", "positive number")
    alignment = s.get("alignment", "name", choices=ALIGNMENTS)
    trigger, staleness = None, {}
    for topic in topics:
        if not has_stamp(message_class(types[topic])):
            raise InterfaceError(s.path, s.at("alignment"), f"stamped observation topics: {topic} ({types[topic]}) "
                                 "has no header to join by", alignment)
    if alignment == "as_of":
        trigger = s.get("trigger", "name", choices=topics)
        limits = s.section("staleness")
        staleness = {topic: int(round(float(limits.get(topic, "positive number")) * 1e9))
                     for topic in topics if topic != trigger}
        limits.done()
    qos = s.section("qos", {})
    chosen = {stream: qos.get(stream, "name", default, QOS_NAMES) for stream, default in STREAMS.items()}
    qos.done()
    timing = Timing(control_period_ns=int(round(period * 1e9)), alignment=alignment, trigger=trigger,
                    staleness_ns=staleness, qos=chosen)
    s.done()
    return timing


def _episodes(s: _Section) -> Episodes:
    episodes = Episodes(reset=s.get("reset", "name", None), proceed=s.get("proceed", "name", None),
                        holding=s.get("holding", "name", None))
    s.done()
    return episodes


def _publishers(s: _Section, needed: list[str]) -> dict:
    allowed = {}
    for topic in needed:
        names = s.get(topic, "list")
        if not all(isinstance(n, str) and n for n in names):
            raise InterfaceError(s.path, s.at(topic), "a list of node names", names)
        allowed[topic] = tuple(names)
    s.done()
    return allowed


def _fault(s: _Section) -> Optional[Fault]:
    if not s.data:
        return None
    fault = Fault(node=s.get("node", "name"), parameter=s.get("parameter", "name"), unit=s.get("unit", "name", ""))
    s.done()
    return fault


def _factory_theta(path: Path, s: _Section) -> Optional[np.ndarray]:
    factory = s.get("factory", "name", None)
    s.done()
    if factory is None:
        return None
    file = (path.parent / factory).resolve()
    try:
        with open(file) as fh:
            return np.asarray(yaml.safe_load(fh)["theta"], np.float64)
    except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError) as err:
        raise InterfaceError(path, s.at("factory"), "a YAML file with a theta matrix", factory, str(err)) from None


def load_interface(path) -> RobotInterface:
    """The validated interface of the YAML file at ``path``; InterfaceError (file, key, expected) otherwise."""
    path = Path(path)
    try:
        with open(path) as fh:
            data = yaml.safe_load(fh)
    except (OSError, yaml.YAMLError) as err:
        raise InterfaceError(path, "(file)", "a readable YAML file", detail=str(err)) from None
    top = _Section(path, "", data)
    features = tuple(_feature(_Section(path, f"observations[{i}]", item))
                     for i, item in enumerate(top.get("observations", "list")))
    names = [f.name for f in features]
    duplicate = next((n for n in names if names.count(n) > 1), None)
    if duplicate:
        raise InterfaceError(path, "observations", "distinct feature names", duplicate)
    topics = tuple(dict.fromkeys(f.topic for f in features))
    types = {}
    for i, f in enumerate(features):
        if types.setdefault(f.topic, f.type) != f.type:
            raise InterfaceError(path, f"observations[{i}].type", f"{types[f.topic]}, the type of {f.topic} above",
                                 f.type)
    actions = _actions(top.section("actions"))
    reward = _reward(top.section("reward"), features)
    timing = _timing(top.section("timing"), topics, types)
    episodes = _episodes(top.section("episodes", {}))
    needed = [*topics, *([reward.topic] if reward.topic else []), *([episodes.holding] if episodes.holding else [])]
    publishers = _publishers(top.section("publishers"), list(dict.fromkeys(needed)))
    interface = RobotInterface(path=path, robot=top.get("robot", "name"), observations=features, actions=actions,
                               reward=reward, timing=timing, episodes=episodes, publishers=publishers,
                               factory_theta=None, fault=_fault(top.section("fault", {})))
    factory = _factory_theta(path, top.section("policy", {}))
    top.done()
    if factory is not None:
        factory = interface.check_theta(factory, f"the factory policy {top.data['policy']['factory']}",
                                        "policy.factory")
    return replace(interface, factory_theta=factory)
