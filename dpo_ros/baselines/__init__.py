"""Randomised reference baselines: GPOMDP ("REINFORCE") and PGPE (thesis §3.1.2)."""
from dpo_ros.baselines.gpomdp import GPOMDP, GaussianPolicy
from dpo_ros.baselines.pgpe import PGPE

__all__ = ["GPOMDP", "GaussianPolicy", "PGPE"]
