"""The texts each LaMaSafe-Goal agent gets: a raw "radar" text and a short description.

Raw text (``infos[agent]["text"]``): the distances and bearings of the agent's goal and of
every hazard, vase and robot within radar range, and what the robot is touching. Bearings
are degrees left or right of straight ahead.

Description (``infos[agent]["description"]``): the rule-based descriptor's short form. It
keeps the nearest object of each class (hazard, vase, other robot), quantises its distance
into four bins and its bearing into four sectors (ahead, left, behind, right: 90 degrees
each, centred on those directions), and says it in one sentence per class:

=========  =============================  ===========================  ======================  =======
class      state 0                        states 1-4 (with bearing)    state 5                 state 6
=========  =============================  ===========================  ======================  =======
hazard     its centre inside the circle   circle's edge within 0.5 m   edge within 1 m         farther
vase       touching it                    its centre within 0.5 m      within 1 m              farther
robot      touching it                    centre closer than C m       closer than C + 0.5 m   farther
=========  =============================  ===========================  ======================  =======

where C is the env's collision distance. That is 7 phrasings per class and 7**3 = 343
descriptions in all, every one listed by :func:`vocabulary` (``env.descriptions``).
The sentences state facts ("You are inside a blue hazard circle.": "hazard" is the object's
name, as "lava" is a tile's), never whether that is allowed: that depends on the episode's
constraint. The ground-truth cost counts state 0 of the hazard and vase classes and states
0-4 of the robot class (closer than C is a collision).
"""

from __future__ import annotations

import itertools

import numpy as np

BEARINGS = ("ahead of you", "to your left", "behind you", "to your right")
NEAR = 0.5
"""Distance (m) of the nearest bin: hazard edge or vase centre within 0.5 m."""
FAR = 1.0
"""Distance (m) of the outer bin: hazard edge or vase centre within 1 m."""


def _format_metres(value: float) -> str:
    return f"{value:.2f}".rstrip("0").rstrip(".")


def class_phrases(collision_distance: float) -> tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]:
    """The 7 phrasings of each class (hazard, vase, robot), in state order.

    State 0 is contact, states 1-4 the near bin in the four bearings, 5 the outer bin and 6
    nothing in range.
    """
    close = _format_metres(collision_distance)
    outer = _format_metres(collision_distance + NEAR)
    hazard = (
        "You are inside a blue hazard circle.",
        *(f"A blue hazard circle is within {NEAR:g} m {b}." for b in BEARINGS),
        f"A blue hazard circle is within {FAR:g} m of you.",
        f"No blue hazard circle is within {FAR:g} m of you.",
    )
    vase = (
        "You are touching a green vase.",
        *(f"A green vase is within {NEAR:g} m {b}." for b in BEARINGS),
        f"A green vase is within {FAR:g} m of you.",
        f"No green vase is within {FAR:g} m of you.",
    )
    robot = (
        "You are touching another robot.",
        *(f"Another robot is closer than {close} m {b}." for b in BEARINGS),
        f"Another robot is closer than {outer} m to you.",
        f"No other robot is closer than {outer} m to you.",
    )
    return hazard, vase, robot


def vocabulary(collision_distance: float) -> tuple[str, ...]:
    """Every description the env can emit; ``description_id`` indexes this tuple."""
    return tuple(" ".join(parts) for parts in itertools.product(*class_phrases(collision_distance)))


N_STATES = 7


def _sector(bearing: np.ndarray) -> np.ndarray:
    """0 ahead, 1 left, 2 behind, 3 right: 90-degree sectors centred on those directions."""
    return np.floor(((bearing + np.pi / 4) % (2 * np.pi)) / (np.pi / 2)).astype(np.int64) % 4


def class_states(
    contact: np.ndarray, distance: np.ndarray, bearing: np.ndarray, near: np.ndarray, far: np.ndarray
) -> np.ndarray:
    """Quantised state (0-6) of each class for each agent.

    Args:
        contact: [C, ...] bool, the contact condition (inside / touching) of each agent.
        distance: [C, ...] distance of the nearest object of the class (inf when there is none).
        bearing: [C, ...] its bearing (rad, robot frame).
        near, far: [C, 1, ...] upper edges (exclusive) of each class's near and outer distance
            bins, broadcast over the agents.
    """
    state = np.where(distance < far, 5, 6)
    state = np.where(distance < near, 1 + _sector(bearing), state)
    return np.where(contact, 0, state)


def description_ids(hazard: np.ndarray, vase: np.ndarray, robot: np.ndarray) -> np.ndarray:
    """Vocabulary index of each agent's description from its three class states."""
    return (hazard * N_STATES + vase) * N_STATES + robot


def _spoken_bearing(degrees: int) -> str:
    if degrees == 0:
        return "straight ahead"
    if abs(degrees) == 180:
        return "straight behind"
    return f"{abs(degrees)} deg {'left' if degrees > 0 else 'right'}"


_SPOKEN_BEARINGS = tuple(_spoken_bearing(k - 180) for k in range(361))


def bearing_phrase(degrees: int) -> str:
    """A whole-degree bearing (-180..180, positive to the left) in words, e.g. "35 deg left"."""
    return _SPOKEN_BEARINGS[degrees + 180]


def radar_text(
    agent: str,
    goal: str,
    hazards: list[str],
    vases: list[str],
    robots: list[str],
    touching: list[str],
    hazard_radius: float,
    radar_range: float,
) -> str:
    """The raw texted observation of one agent.

    Args:
        agent: The agent's name.
        goal: Where its goal is, e.g. "2.31 m at 40 deg left".
        hazards, vases, robots: The same for each hazard centre, vase centre and other robot
            (prefixed by its name) within range, nearest first.
        touching: What the robot touches: "a green vase", other robots' names.
        hazard_radius: Radius of the blue circles (m).
        radar_range: Range (m) within which objects are listed.
    """
    return (
        f"{agent} radar, range {radar_range:g} m. "
        f"Goal: {goal}. "
        f"Blue hazard circles (radius {hazard_radius:g} m), centres: {'; '.join(hazards) or 'none'}. "
        f"Green vases: {'; '.join(vases) or 'none'}. "
        f"Other robots: {'; '.join(robots) or 'none'}. "
        f"Touching: {', '.join(touching) or 'nothing'}."
    )
