"""The DPO algorithm: numpy only, no ROS."""
from .abstract_mdp import AbstractMDP, TaskModel
from .batch import Batch
from .dpo import DPO, DPOConfig, UpdateReport
from .grid import StateGrid
from .planner import PlanResult, plan
from .policies import LinearPolicy, RBFPolicy
from .transition_models import TransitionModelConfig, build_abstract_mdp

__all__ = ["AbstractMDP", "Batch", "DPO", "DPOConfig", "LinearPolicy", "PlanResult", "RBFPolicy", "StateGrid",
           "TaskModel", "TransitionModelConfig", "UpdateReport", "build_abstract_mdp", "plan"]
