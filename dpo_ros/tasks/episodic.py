"""What every vectorised numpy task shares: horizon and discount from its config."""
from __future__ import annotations


class EpisodicTask:
    """Mixin for tasks whose ``config`` has ``horizon`` and ``gamma``."""

    config: object

    @property
    def horizon(self) -> int:
        return self.config.horizon

    @property
    def gamma(self) -> float:
        return self.config.gamma
