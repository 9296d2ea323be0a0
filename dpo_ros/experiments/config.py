"""The experiment layer's name for ``dpo_ros.learning.config`` (the learner node reads configs without this layer)."""
from ..learning.config import (ConfigError, load_task_config, parse_assignment, resolve_config,  # noqa: F401
                               resolve_with_options, set_key)
