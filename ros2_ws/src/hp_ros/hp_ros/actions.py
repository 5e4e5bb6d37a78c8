"""Sending an action goal so that a lost answer does not lose the goal.

With Fast DDS a goal can go unanswered right after the server was discovered: the client saw
the server ready, but the server's reply writer has not matched the client's reply reader
yet; its ``send_goal_response`` then fails (rclpy's action server logs "Failed to send goal
response" and does not execute the goal), or the request itself reached no reader, and the
goal is never answered. :func:`send_goal`
sends the goal again, as a new goal, when no answer came within ``answer_within_s``; an
earlier attempt that is accepted after all is cancelled, so one goal at most runs.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

__all__ = ["GOAL_ANSWER_S", "send_goal"]

#: How long a goal may go unanswered before it is sent again [s] (an answer takes milliseconds
#: on a loaded 2-core machine once both sides have matched).
GOAL_ANSWER_S = 10.0


def send_goal(client: Any, goal: Any, name: str, wait: Callable[[Any, float], bool], *, attempts: int = 3,
              answer_within_s: float = GOAL_ANSWER_S, feedback_callback: Callable[[Any], None] | None = None,
              log: Callable[[str], object] | None = None) -> Any:
    """Send ``goal`` on the rclpy ``ActionClient`` ``client`` (its action called ``name``) and
    return the server's goal handle (``accepted`` says whether it took it).

    ``wait(future, timeout_s)`` spins the client's executor until ``future`` is done or
    ``timeout_s`` passed and returns whether it is done. Raises TimeoutError when none of the
    ``attempts`` was answered; ``log`` is told of every attempt sent again."""
    if attempts < 1:
        raise ValueError(f"attempts = {attempts}: must be at least 1")
    for attempt in range(1, attempts + 1):
        future = client.send_goal_async(goal, feedback_callback=feedback_callback)
        if wait(future, answer_within_s):
            return future.result()
        future.add_done_callback(_cancel_if_accepted)  # a late acceptance: that goal must not run
        if log is not None and attempt < attempts:
            log(f"no answer to the goal on {name} within {answer_within_s:g} s (attempt {attempt} of {attempts}); "
                f"sending it again")
    raise TimeoutError(f"no answer to the goal on {name} in {attempts} attempts of {answer_within_s:g} s each")


def _cancel_if_accepted(future: Any) -> None:
    handle = future.result()
    if handle is not None and handle.accepted:
        handle.cancel_goal_async()
