"""Drive managed nodes through the standard lifecycle over their ``~/change_state`` services (nav2's model).

``bring_up`` configures and activates the nodes in order; ``bring_down``
takes them, in reverse order, from whatever state they are in through
deactivate → cleanup → shutdown to finalized (which ends a dpo_ros node's
process). A node is named by its fully qualified name, e.g. ``/controller``.
"""
from __future__ import annotations

from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState

from .ros_client import Session

# The transition that leads from each primary state towards finalized.
TOWARDS_FINALIZED = {State.PRIMARY_STATE_ACTIVE: Transition.TRANSITION_DEACTIVATE,
                     State.PRIMARY_STATE_INACTIVE: Transition.TRANSITION_CLEANUP,
                     State.PRIMARY_STATE_UNCONFIGURED: Transition.TRANSITION_UNCONFIGURED_SHUTDOWN}
TRANSITION_NAMES = {Transition.TRANSITION_CONFIGURE: "configure", Transition.TRANSITION_ACTIVATE: "activate",
                    Transition.TRANSITION_DEACTIVATE: "deactivate", Transition.TRANSITION_CLEANUP: "cleanup",
                    Transition.TRANSITION_UNCONFIGURED_SHUTDOWN: "shutdown"}


GOAL_STATES = {Transition.TRANSITION_CONFIGURE: "inactive", Transition.TRANSITION_ACTIVATE: "active",
               Transition.TRANSITION_DEACTIVATE: "inactive", Transition.TRANSITION_CLEANUP: "unconfigured",
               Transition.TRANSITION_UNCONFIGURED_SHUTDOWN: "finalized"}


class TransitionFailed(RuntimeError):
    pass


def get_state(session: Session, node: str, timeout: float = 10.0) -> str:
    """The node's primary state label (``unconfigured``, ``inactive``, ``active``, ``finalized``)."""
    return session.call(GetState, f"{node}/get_state", GetState.Request(), timeout).current_state.label


def change_state(session: Session, node: str, transition: int, timeout: float = 10.0) -> None:
    # By label as well as id: rclpy answers a label the current state has no transition for with success = False,
    # while an id it has none for raises inside the node's service callback and ends the node (a request resent
    # or delivered twice would otherwise kill the node it repeats a transition for).
    request = ChangeState.Request(transition=Transition(id=transition, label=TRANSITION_NAMES[transition]))
    if not session.call(ChangeState, f"{node}/change_state", request, timeout).success:
        state = get_state(session, node)
        if state != GOAL_STATES[transition]:  # else a resent request found the transition done by the first one
            raise TransitionFailed(f"{node} refused the {TRANSITION_NAMES[transition]} transition (it is {state})")


def bring_up(session: Session, nodes: list[str], timeout: float = 10.0) -> None:
    for node in nodes:
        change_state(session, node, Transition.TRANSITION_CONFIGURE, timeout)
        change_state(session, node, Transition.TRANSITION_ACTIVATE, timeout)


def bring_down(session: Session, nodes: list[str], timeout: float = 10.0) -> None:
    for node in reversed(nodes):
        state = _primary_state(session, node, timeout)
        while state in TOWARDS_FINALIZED:
            transition = TOWARDS_FINALIZED[state]
            change_state(session, node, transition, timeout)
            if transition == Transition.TRANSITION_UNCONFIGURED_SHUTDOWN:
                break  # finalized: a dpo_ros node's process ends here, so there is nobody left to ask
            state = _primary_state(session, node, timeout)


def _primary_state(session: Session, node: str, timeout: float) -> int:
    return session.call(GetState, f"{node}/get_state", GetState.Request(), timeout).current_state.id
