"""The workflows: find something, report what was seen, look before moving, learn the place
from a video first."""

from __future__ import annotations

from collections.abc import Callable

from mcp.server.mcpserver import UserMessage

_RULES = """Rules for driving this robot:
- Motion tools (find_object, navigate_to) move a real or simulated robot and may take minutes;
  only one runs at a time. Read-only tools (list_objects, get_value_map, get_observation,
  get_status) never move it and answer while a motion call runs. preview_video never moves it
  either; it learns the place from a video so that later searches are faster.
- Positions are meters in the robot's map frame (x, y on the floor, z up); the origin is where
  mapping began, not a room landmark, so describe places by the objects near them.
- If a result says stop_reason 'cancelled', 'step_limit' or 'not_found', say so plainly; never
  claim the object was found unless found is true.
- If the user says stop, call stop at once."""


def find_and_report(what: str) -> list[UserMessage]:
    """Find an object and report where it is."""
    return [
        UserMessage(
            f"""Find {what!r} with the robot.

1. Call list_objects with query={what!r}. If an object with a matching label has
   similarity >= 0.8 and confidence >= 0.5, call navigate_to with its id.
2. Otherwise call find_object with query={what!r} (it explores on its own).
3. Report: found or not, the object's label and id, its position (x, y) in meters, how far
   the robot ended from it, steps and meters walked. If it was not found, say why
   (stop_reason) and offer get_value_map({what!r}) to show where it might be.

{_RULES}"""
        )
    ]


def what_have_you_seen() -> list[UserMessage]:
    """Summarise the map without moving."""
    return [
        UserMessage(
            f"""Tell me what the robot has seen so far, without moving it.

Call get_status, then list_objects (limit 50). Group the objects by label, give each group's
count and rough positions, and mention the mapped area in square meters. Do not call
find_object or navigate_to.

{_RULES}"""
        )
    ]


def look_before_moving(what: str) -> list[UserMessage]:
    """Show the plan for finding something before the robot moves."""
    return [
        UserMessage(
            f"""Before the robot moves, show me how it would look for {what!r}.

Call get_observation (what the camera sees now) and get_value_map with query={what!r}.
Describe the most promising places from top_cells, then ask me whether to call find_object.

{_RULES}"""
        )
    ]


def learn_from_video(video: str, what: str) -> list[UserMessage]:
    """Learn the place from a video, then find something in it."""
    return [
        UserMessage(
            f"""Use the video {video!r} of this place, then find {what!r}.

1. Call preview_video with path={video!r}. Report what it found (objects per label, mapped
   area) and whether it attached to the robot's map. If it reports an error, say so and stop.
2. Call find_object with query={what!r}. If the video showed it, the robot heads there and
   checks it with its own camera; if not, it explores the rest first.
3. Report as for any search (found or not, position, steps), and whether the video attached
   (get_status lists the videos). A video of another place never attaches: say so if that
   is what happened.

{_RULES}"""
        )
    ]


PROMPTS: tuple[tuple[Callable[..., list[UserMessage]], str, str], ...] = (
    (find_and_report, "Find an object", "Find an object with the robot and report where it is."),
    (what_have_you_seen, "What have you seen?", "Summarise the map without moving."),
    (look_before_moving, "Look before moving", "Show the value map and plan before moving."),
    (
        learn_from_video,
        "Learn the place from a video",
        "Preview a video of the place, then find an object in it.",
    ),
)
