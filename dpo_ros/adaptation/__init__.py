"""The adaptation loop shared by the offline runner and the ROS learner: guard, excitation, DPO update, decision."""
from .excitation import Excitation, ExcitationConfig
from .guard import Guard, GuardConfig, Verdict
from .loop import AdaptationLoop, Step, step_records

__all__ = ["AdaptationLoop", "Excitation", "ExcitationConfig", "Guard", "GuardConfig", "Step", "Verdict",
           "step_records"]
