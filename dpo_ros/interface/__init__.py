"""The robot interface: the one place a robot is described to the nodes (docs/robots.md). No node imports here."""
from .schema import InterfaceError, RobotInterface, load_interface

__all__ = ["InterfaceError", "RobotInterface", "load_interface"]
