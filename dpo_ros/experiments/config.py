"""The experiment layer's name for ``dpo_ros.learning.config`` (the learner node reads configs without this layer)."""
from ..learning.config import ConfigError, load_task_config, parse_assignment, resolve_config, resolve_with_options, set_key  # noqa: F401,E501
