"""The experiment layer's name for ``dpo_ros.learning.recovery`` (the learner node reports recovery without it)."""
from ..learning.recovery import fault_gap, recovery, recovery_text  # noqa: F401
