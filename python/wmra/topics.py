"""The key expressions a planner uses, namespaced by a run id: ``wmra/<run>/<topic>``.

The Python twin of the part of ``proto/src/topics.rs`` that concerns planners (that file is the
one table of every key).
"""

from __future__ import annotations

import re

DEFAULT_RUN = "default"
PLANNER = "planner"
"""The service name in liveliness tokens and Event sources."""

_NAME = re.compile(r"[A-Za-z0-9_-]{1,64}")


def validate_name(value: str, what: str = "name") -> str:
    """A run id or planner name: 1..=64 characters of ``[A-Za-z0-9_-]``."""
    if not _NAME.fullmatch(value):
        raise ValueError(f"{what} {value!r} is invalid: must be 1..=64 characters of [A-Za-z0-9_-]")
    return value


class Topics:
    """Every key one planner of run ``run`` uses."""

    def __init__(self, run: str):
        self.run = validate_name(run, "run id")

    def _key(self, topic: str) -> str:
        return f"wmra/{self.run}/{topic}"

    def admission(self, planner: str) -> str:
        """Admissions of goals addressed to ``planner`` (plant -> that planner)."""
        return self._key(f"admission/{planner}")

    def plan(self, planner: str) -> str:
        """``planner``'s results (that planner only -> dynamics, bridge, which read ``plan/*``).

        Only ``planner/<planner>`` puts here: a result on another planner's key is refused,
        and the secured router lets each planner identity put on its own key only."""
        return self._key(f"plan/{planner}")

    def plan_history(self, planner: str) -> str:
        """The queryable holding ``planner``'s results."""
        return self._key(f"plan/history/{planner}")

    def planner_info(self, planner: str) -> str:
        """The queryable describing ``planner`` (``PlannerInfo``, read by ``wmra planners``)."""
        return self._key(f"planners/{planner}")

    def event(self) -> str:
        """Every role's Events (``event/*``): what a listener subscribes to."""
        return self._key("event/*")

    def event_from(self, role: str) -> str:
        """The Events of ``role`` (``plant``, ``planner``, ``dynamics``, ``bridge``, ``cli``):
        only that role puts here (header source ``<role>/<instance>``; the secured router lets
        only its identities put on this key)."""
        return self._key(f"event/{role}")

    def alive(self, service: str, instance: str) -> str:
        """Liveliness token of one service instance."""
        return self._key(f"alive/{service}/{instance}")
