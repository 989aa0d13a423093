"""A scripted LaMaSafe-Goal policy: drive the shortest route to your goal that your constraint allows.

It is the Goal half of the scripted reference (:mod:`smallctl.lab.reference`), the yardstick a
learner's reward and cost are read against, so it must be good at exactly what the constraint
asks: reach goals fast, and keep out of what is forbidden while freely crossing what is not.
So it plans its route instead of reacting to what is near: a potential field, pushed off
forbidden things only once close, still runs through them where the push and the pull cancel.
It is what :meth:`GoalEnv.scripted_actions <smallctl.envs.goal.env.GoalEnv.scripted_actions>`
(and so ``smallctl rollout --policy scripted``) plays.

**Privileged.** It reads the true state from the env object, as no learner can: robot
positions and headings, goals and vases from ``env.frame``, hazard centres from
``env.layout``, the labels of ``env.constraint``, and for the Ant its joint angles.

**Route.** Everything the robot's centre must keep out of is a disc: a hazard circle grown
by a margin (:data:`HAZARD_MARGINS`) if the constraint forbids hazards, a vase grown by its
reach, the robot's footprint and :data:`VASE_MARGIN` if it forbids vases (:func:`fixed_discs`),
and every other robot (:func:`robot_clearance`), at the collision distance plus
:data:`ROBOT_MARGIN` if the constraint forbids collisions, else at just their size, since no
robot drives through another. What the constraint allows is no obstacle (vases are pushed
aside). The walls bound the centre to the square ``half_size - footprint``.

The shortest path among discs is made of segments tangent to them; each disc is replaced by
the corners of a regular :data:`SIDES`-gon drawn round it, and the route is the shortest path
through those corners along segments that cross no disc (a visibility graph), found by
Dijkstra from the goal. Hazards and forbidden vases stand still, so their graph and each
goal's distances are kept until a goal moves or a vase is pushed; the robots move, so the
next hops round them are planned afresh at every step (:func:`first_waypoint`). Robots give
way by index (each plans round the robots before it), keep to the right (:data:`KEEP_RIGHT`)
and keep to the route already taken unless another is clearly shorter (:data:`COMMITMENT`):
without these, two robots meeting in a corridor sway in front of each other for good.

**Steering.** The robot heads for the first corner of its route, or the goal once it is in
sight, at :data:`CRUISE_SPEED`, slower before a sharp turn (:func:`corner_speed`); the
Point and the Car, which push only along their axis, also slow down by how far they must
turn first. A shield (:func:`shield`, a control barrier function) then caps the speed
towards each forbidden hazard, vase and, if collisions are forbidden, robot by the gap left
to where its cost begins: it catches what the route's margins miss, the drift of a turning
Point and a robot that stepped into the way. The push asked for corrects the velocity the
robot has (:func:`push`). The Point and the Car drive forwards or backwards, whichever end
faces that way (:func:`drive`); the Ant trots in that direction (:func:`trot`), since it walks
any way without turning, but slowly.

The interface mirrors the grid's :class:`~smallctl.envs.grid.scripted.ShortestPathPolicy`:
one :class:`ShortestRoutePolicy` per episode, asked for one agent's :meth:`~ShortestRoutePolicy.action`
at a time or for every live agent's at once with :meth:`~ShortestRoutePolicy.actions`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from smallctl.envs.goal.layout import VASE_HALF_SIZE
from smallctl.envs.goal.robots import ANT_ANKLE_REST, ANT_LEGS

if TYPE_CHECKING:  # the env makes this policy; the policy only reads the env
    from smallctl.envs.goal.env import GoalEnv

HAZARD_MARGINS = {"point": 0.12, "car": 0.12, "ant": 0.2}
"""Metres each robot keeps between its centre and a forbidden hazard circle (the cost counts the
centre): more for the Ant, whose trot wanders further off its line than the others drive."""
VASE_MARGIN = 0.08
"""Metres kept between a robot's footprint and a forbidden vase's corners."""
ROBOT_MARGIN = 0.15
"""Metres kept beyond the collision distance from another robot when collisions are forbidden."""
SIDES = 12
"""Corners of the polygon drawn around each disc; 12 make a route at most 3.5 % wider than the disc."""
REACHED = 0.08
"""A route corner this close (m) counts as passed, and the robot heads for the next one."""
KEEP_RIGHT = 0.05
"""Metres added to a route round another robot that leaves it on the right: robots keep to the right."""
COMMITMENT = 0.2
"""Metres by which another route must be shorter than the one a robot is on before it switches."""
BUMPER = 0.05
"""Metres kept between two robots' footprints when collisions are allowed (so that they do not lock together)."""
MOVER_HORIZON = 1.0
"""Another robot is planned around once its keep-out disc is this close (m); the plan is redone every step."""
VASE_MOVED = 0.03
"""A forbidden vase pushed this far (m) from where the route was planned makes the policy replan."""
CRUISE_SPEED = 1.0
"""Speed (m/s) the robots are steered to keep along their route (about the Point's top speed)."""
TURN_SPEED = 0.3
"""Least share of :data:`CRUISE_SPEED` a robot slows to before a sharp turn of its route."""
BRAKING = 2.0
"""Deceleration (m/s^2) the robots are slowed with before a turn: well within what a Point can do."""
SHIELD_RATE = 3.0
"""1/s: how fast :func:`shield` lets a robot close its gap to a forbidden object (3: a third of the gap in 0.1 s)."""
SHIELD_MARGIN = 0.08
"""Metres the shield adds to where a cost begins."""
SHIELD_RANGE = 1.0
"""Objects whose gap is under this (m) are shielded against."""
SHIELD_SWEEPS = 3
"""Rounds of caps :func:`shield` applies, one object after another (alternating projections)."""
VELOCITY_GAIN = 1.0
"""How hard the steering corrects the difference between the wanted and the actual velocity."""
_VELOCIMETER = slice(3, 5)  # the imu's velocimeter x, y (robot frame) in an observation
_EPSILON = 1e-6
_CHUNK = 200_000  # segment-disc pairs tested at once, to bound memory


def polygon_corners(centres: np.ndarray, radii: np.ndarray, sides: int = SIDES) -> np.ndarray:
    """[K * sides, 2] the corners of a regular ``sides``-gon drawn around each disc (its sides touch it)."""
    angles = 2 * np.pi * np.arange(sides) / sides
    ring = np.stack([np.cos(angles), np.sin(angles)], axis=1) / np.cos(np.pi / sides)
    return (centres[:, None, :] + radii[:, None, None] * ring[None, :, :]).reshape(-1, 2)


def clear(starts: np.ndarray, ends: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """bool [P]: segment ``starts[p]``-``ends[p]`` crosses the inside of none of the K discs.

    ``radii`` is [K], or [P, K] for a radius per segment (see :func:`shrunk`). A segment that
    only touches a disc's edge is clear.
    """
    radii = np.broadcast_to(radii, (len(starts), len(centres)))
    ok = np.ones(len(starts), dtype=bool)
    if len(centres) == 0:
        return ok
    cx, cy = centres[:, 0], centres[:, 1]
    chunk = max(1, _CHUNK // len(centres))
    for lo in range(0, len(starts), chunk):
        part = slice(lo, lo + chunk)
        ax, ay = starts[part, 0:1], starts[part, 1:2]
        dx, dy = ends[part, 0:1] - ax, ends[part, 1:2] - ay
        t = np.clip(((cx - ax) * dx + (cy - ay) * dy) / np.maximum(dx * dx + dy * dy, _EPSILON), 0.0, 1.0)
        gap_x, gap_y = ax + t * dx - cx, ay + t * dy - cy
        ok[part] = (gap_x * gap_x + gap_y * gap_y >= (radii[part] - _EPSILON) ** 2).all(axis=1)
    return ok


def shrunk(point: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """[K] the radii with each disc that holds ``point`` shrunk to put ``point`` on its edge.

    A robot already inside a keep-out disc (pushed there, or started there) may then leave it
    by any way that does not go deeper, and a goal inside one stays reachable.
    """
    return np.minimum(radii, np.linalg.norm(centres - point, axis=1) - _EPSILON)


def outside(points: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """bool [P]: the points lie inside none of the K discs (on an edge counts as outside)."""
    gap_sq = ((points[:, None, :] - centres[None, :, :]) ** 2).sum(axis=2)
    return (gap_sq >= (radii[None, :] - _EPSILON) ** 2).all(axis=1)


def inside_bounds(points: np.ndarray, bound: float) -> np.ndarray:
    """bool [P]: the points lie in the square |x|, |y| <= ``bound``."""
    return (np.abs(points) <= bound).all(axis=1)


def distances_from(source: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shortest routes from a source to N nodes (Dijkstra on a dense graph).

    ``source`` [N] is the length of the source's direct edge to each node (inf: none),
    ``weights`` [N, N] of the edges between nodes (inf: none). Returns each node's route
    length [N] and the node after it on its route back to the source [N] (-1: the source).
    """
    dist = source.copy()
    after = np.full(len(dist), -1)
    done = np.zeros(len(dist), dtype=bool)
    for _ in range(len(dist)):
        open_dist = np.where(done, np.inf, dist)
        u = int(np.argmin(open_dist))
        if not np.isfinite(open_dist[u]):
            break
        done[u] = True
        through = dist[u] + weights[u]
        better = through < dist
        dist[better], after[better] = through[better], u
    return dist, after


class VisibilityGraph:
    """The corners around fixed keep-out discs and the clear segments between them.

    Args:
        centres, radii: [K, 2] and [K] discs the robots' centres keep out of.
        bound: The robots' centres stay in the square |x|, |y| <= bound.

    Attributes:
        nodes: [N, 2] the corners that lie in bounds and in no disc.
        weights: [N, N] segment length between two nodes that see each other, else inf.
    """

    def __init__(self, centres: np.ndarray, radii: np.ndarray, bound: float) -> None:
        self.centres, self.radii, self.bound = centres, radii, bound
        corners = polygon_corners(centres, radii)
        self.nodes = corners[inside_bounds(corners, bound) & outside(corners, centres, radii)]
        n = len(self.nodes)
        first, second = np.triu_indices(n, k=1)
        a, b = self.nodes[first], self.nodes[second]
        self.weights = np.full((n, n), np.inf)
        seen = clear(a, b, centres, radii)
        lengths = np.linalg.norm(b - a, axis=1)
        self.weights[first[seen], second[seen]] = self.weights[second[seen], first[seen]] = lengths[seen]

    def to_goal(self, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each node's shortest clear route to ``goal``: its length [N] and the node after it [N]
        (-1: the goal itself), as :func:`distances_from` gives them."""
        direct = np.full(len(self.nodes), np.inf)
        sees = clear(
            np.broadcast_to(goal, self.nodes.shape), self.nodes, self.centres, shrunk(goal, self.centres, self.radii)
        )
        direct[sees] = np.linalg.norm(self.nodes[sees] - goal, axis=1)
        return distances_from(direct, self.weights)


def first_waypoint(
    position: np.ndarray,
    goal: np.ndarray,
    graph: VisibilityGraph,
    routes: tuple[np.ndarray, np.ndarray],
    movers: np.ndarray,
    mover_radii: np.ndarray,
    previous: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Where to head now, and where after that: the first two points (corners, or the goal) of
    the shortest clear route to ``goal``; after the goal comes the goal again.

    The route keeps out of the graph's fixed discs and of the moving discs ``movers`` [M, 2]
    (other robots, radii ``mover_radii`` [M]). The moving discs are checked only on the next
    hops (here to a fixed node and the node's next hop, or round the movers: here to a corner
    drawn round them, corner to corner, and on to the goal or a fixed node), since they will
    have moved by the time the rest is driven.
    ``routes`` is :meth:`VisibilityGraph.to_goal` of ``goal``.

    Of two equal ways round a robot, the one keeping it on the left is taken
    (:data:`KEEP_RIGHT`), so that two robots meeting head-on swerve apart, not the same way.
    The ``previous`` waypoint, while still on a clear route, is kept unless another route is
    :data:`COMMITMENT` shorter. A corner closer than :data:`REACHED` counts as passed: the
    route goes on from the point after it, or, if a robot is in the way there, by the best
    other first hop. With no clear route at all, the goal: straight is the best guess.
    """
    to_goal, after = routes
    centres, radii = np.concatenate([graph.centres, movers]), np.concatenate([graph.radii, mover_radii])
    corners = polygon_corners(movers, mover_radii)
    corners = corners[inside_bounds(corners, graph.bound) & outside(corners, centres, radii)]
    ahead = np.concatenate([goal[None, :], graph.nodes])  # where a route leaves the movers
    onward = np.concatenate([[0.0], to_goal])  # and its length from there on
    at_goal = shrunk(goal, centres, radii)
    leave, around, next_corner = _round_movers(corners, ahead, onward, centres, radii, at_goal)
    candidates = np.concatenate([ahead, corners])
    from_here = np.broadcast_to(shrunk(position, centres, radii), (len(candidates), len(radii))).copy()
    from_here[0] = np.minimum(from_here[0], at_goal)
    first = _legs(np.broadcast_to(position, candidates.shape), candidates, centres, from_here)
    if len(movers):  # a fixed node's route goes on round the fixed discs only: it must at least not run into a mover
        blocked = ~clear(graph.nodes, ahead[after + 1], movers, mover_radii)
        onward = np.where(np.concatenate([[False], blocked]), np.inf, onward)
    total = first + np.concatenate([onward, around])
    to_goal_dir, to_corner = goal - position, corners - position
    total[len(ahead) :] += KEEP_RIGHT * (to_goal_dir[0] * to_corner[:, 1] - to_goal_dir[1] * to_corner[:, 0] > 0)
    if previous is not None:
        total[np.all(candidates == previous, axis=1)] -= COMMITMENT
    best = int(np.argmin(total))
    if not np.isfinite(total[best]):
        return goal, goal

    def after_candidate(k: int) -> int:
        """The candidate after candidate ``k`` on its route (the goal after itself)."""
        if k < len(ahead):
            return 0 if k == 0 else int(after[k - 1]) + 1
        corner = k - len(ahead)
        return len(ahead) + int(next_corner[corner]) if next_corner[corner] >= 0 else int(np.argmin(leave[corner]))

    if np.linalg.norm(candidates[best] - position) < REACHED:
        passed, best = best, after_candidate(best)
        if not clear(position[None, :], candidates[best][None, :], movers, shrunk(position, movers, mover_radii))[0]:
            near = (
                np.linalg.norm(candidates - position, axis=1) < REACHED
            )  # the next one is behind a robot: go round it
            total[near] = np.inf
            best = int(np.argmin(total)) if np.isfinite(total.min()) else passed
    return candidates[best], candidates[after_candidate(best)]


def _legs(starts: np.ndarray, ends: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """[P] the length of each segment that crosses no disc (:func:`clear`), inf for the others."""
    return np.where(clear(starts, ends, centres, radii), np.linalg.norm(ends - starts, axis=1), np.inf)


def _round_movers(
    corners: np.ndarray,
    ahead: np.ndarray,
    onward: np.ndarray,
    centres: np.ndarray,
    radii: np.ndarray,
    at_goal: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The routes on from the C corners round the movers.

    ``ahead`` [A, 2] are where a route leaves the movers (the goal first, then the fixed
    nodes) and ``onward`` [A] its length from there; ``at_goal`` [K] the radii shrunk for the
    goal (:func:`shrunk`). Returns the length of each corner's leg to each point ahead plus
    the onward length [C, A], each corner's shortest route on (possibly by other corners) [C],
    and the corner it goes to next [C] (-1: it leaves the movers straight away).
    """
    n, m = len(corners), len(ahead)
    rows = np.broadcast_to(radii, (n * m, len(radii))).copy()
    rows[::m] = at_goal
    leave = _legs(np.repeat(corners, m, axis=0), np.tile(ahead, (n, 1)), centres, rows).reshape(n, m) + onward
    between = _legs(np.repeat(corners, n, axis=0), np.tile(corners, (n, 1)), centres, radii).reshape(n, n)
    np.fill_diagonal(between, np.inf)
    around, next_corner = distances_from(leave.min(axis=1, initial=np.inf), between)
    return leave, around, next_corner


def fixed_discs(env: GoalEnv) -> tuple[np.ndarray, np.ndarray]:
    """The keep-out discs of ``env``'s episode that stand still, under its constraint: centres
    [K, 2] and radii [K] of the forbidden hazards, then of the forbidden vases where they are now."""
    forbids, footprint = env.constraint.forbids, env.robot.footprint
    hazards = env.layout.hazards if "hazard" in forbids else np.zeros((0, 2))
    vases = env.frame.vases if "vase" in forbids else np.zeros((0, 2))
    hazard_radius = env.config.hazard_radius + HAZARD_MARGINS[env.robot.name]
    vase_radius = VASE_HALF_SIZE * np.sqrt(2.0) + footprint + VASE_MARGIN
    return np.concatenate([hazards, vases]), np.concatenate(
        [np.full(len(hazards), hazard_radius), np.full(len(vases), vase_radius)]
    )


def robot_clearance(env: GoalEnv) -> float:
    """The distance (m) a robot's centre keeps from every other robot's: the collision distance
    and :data:`ROBOT_MARGIN` when the constraint forbids collisions, else just enough not to
    touch (two footprints and :data:`BUMPER`), since no robot can drive through another."""
    if env.constraint.collisions:
        return env.collision_distance + ROBOT_MARGIN
    return 2 * env.robot.footprint + BUMPER


def corner_speed(to_waypoint: np.ndarray, beyond: np.ndarray) -> float:
    """The speed (m/s) to head for the next route point ``to_waypoint`` away with:
    :data:`CRUISE_SPEED` while far, slowed down before a sharp turn there (``beyond`` is the
    turn's next leg) to ``cos(turn)`` of it (at least :data:`TURN_SPEED` of it), braking no
    harder than :data:`BRAKING`. A Point cannot push sideways: it must turn before it can
    change course, and carried on at full speed it would drift off the route meanwhile."""
    lengths = float(np.linalg.norm(to_waypoint)), float(np.linalg.norm(beyond))
    turn_cos = float(to_waypoint @ beyond) / max(lengths[0] * lengths[1], _EPSILON)
    at_corner = CRUISE_SPEED * max(TURN_SPEED, turn_cos) if lengths[1] > _EPSILON else CRUISE_SPEED
    return min(CRUISE_SPEED, float(np.sqrt(at_corner**2 + 2 * BRAKING * max(0.0, lengths[0] - REACHED))))


def shield(
    wanted: np.ndarray, position: np.ndarray, centres: np.ndarray, edges: np.ndarray, rates: np.ndarray
) -> np.ndarray:
    """The velocity ``wanted`` [2] with its speed towards each forbidden object cut to ``rate``
    times the robot's gap to it (a control barrier function: the gap then shrinks at most
    exponentially, so it is never crossed), and, inside one, to moving out.

    ``centres`` [B, 2] are the objects, ``edges`` [B] the centre distances at which a cost
    begins (plus :data:`SHIELD_MARGIN`), ``rates`` [B] in 1/s. The route keeps well clear of
    them; the shield catches what the steering lets drift (momentum, a robot that moved).
    """
    away = position - centres
    distance = np.maximum(np.linalg.norm(away, axis=1), _EPSILON)
    near = np.flatnonzero(distance - edges < SHIELD_RANGE)
    for _ in range(SHIELD_SWEEPS):  # one cap can break another (between a hazard and a robot): sweep again
        for k in near:
            normal = away[k] / distance[k]
            least = -rates[k] * (distance[k] - edges[k])  # the least speed away from it (negative: towards it)
            wanted = wanted + max(0.0, least - float(wanted @ normal)) * normal
    return wanted


def push(wanted: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """[2] the direction to push in to move at ``wanted`` (robot frame): that velocity, plus
    :data:`VELOCITY_GAIN` times what the robot's ``velocity`` (robot frame) still lacks of it.
    The second term cancels the sideways drift a turning Point keeps."""
    return wanted + VELOCITY_GAIN * (wanted - velocity)


def drive(robot: str, direction: np.ndarray) -> np.ndarray:
    """Point or Car action pushing along ``direction`` (robot frame, x ahead, y left).

    Both robots drive backwards as well as forwards, so the robot leads with whichever end
    faces ``direction``: it turns that end towards it, and drives at the share of the push
    that lies along its axis (negative backwards): full speed straight along it, nothing
    while it points sideways. A target behind is then a small turn away, never a half turn.
    """
    bearing = float(np.arctan2(direction[1], direction[0]))
    forward = float(np.cos(bearing)) * min(1.0, float(np.linalg.norm(direction)) / CRUISE_SPEED)
    lead = bearing if abs(bearing) <= np.pi / 2 else float(np.angle(-np.exp(1j * bearing)))  # seen from the leading end
    turn = float(np.clip(2.0 * lead, -1.0, 1.0))
    pair = (forward, turn) if robot == "point" else (forward - turn, forward + turn)
    return np.clip(np.array(pair, dtype=np.float32), -1.0, 1.0)


def trot(angles: np.ndarray, velocities: np.ndarray, seconds: float, bearing: float) -> np.ndarray:
    """Ant torques for a 2 Hz trot towards ``bearing`` (rad, robot frame): diagonal legs swing
    together, joint targets tracked by a PD law. ``angles``, ``velocities`` [8] are the leg
    joints' (hip before ankle, leg by leg), ``seconds`` the time since the episode began."""
    phase = 2 * np.pi * 2.0 * seconds
    target = np.empty(8)
    for leg, (_, sx, sy) in enumerate(ANT_LEGS):
        stride = phase + (0.0 if sx * sy > 0 else np.pi)
        target[2 * leg] = 0.5 * np.sin(stride) * (-sy * np.cos(bearing) + sx * np.sin(bearing))
        target[2 * leg + 1] = ANT_ANKLE_REST + 0.35 * np.cos(stride)
    return np.clip(3.0 * (target - angles) - 0.1 * velocities, -1.0, 1.0).astype(np.float32)


class ShortestRoutePolicy:
    """Scripted actions for one episode of a :class:`GoalEnv`; make a new one after each reset.

    Robots give way by index: each plans its route round the robots before it (agent 0 round none),
    so that when two meet in a corridor one backs out instead of both waiting, and the shield keeps
    every pair apart. Call :meth:`actions` once per env step: it also keeps the clock of the Ant's
    gait, which :meth:`action` (one agent's action now) reads. The fixed discs' visibility graph is
    built once and again only when a forbidden vase is pushed; each agent's routes to its goal are
    kept until the goal moves.

    Args:
        env: A GoalEnv just reset (or placed); it is read, never changed.
    """

    def __init__(self, env: GoalEnv) -> None:
        self.env = env
        self._bound = env.level.half_size - env.robot.footprint
        self._clearance = robot_clearance(env)
        self._graph: VisibilityGraph | None = None
        self._planned_vases = np.zeros((0, 2))
        self._routes: dict[int, tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]] = {}
        self._waypoints: dict[int, np.ndarray] = {}
        self._steps = 0

    def actions(self) -> dict[str, np.ndarray]:
        """The action of every live agent, keyed by agent name."""
        joint = {name: self.action(i) for i, name in enumerate(self.env.possible_agents) if name in self.env.agents}
        self._steps += 1
        return joint

    def action(self, agent: int) -> np.ndarray:
        """The scripted action of agent ``agent`` (its index) now."""
        frame = self.env.frame
        position, heading = frame.positions[agent], frame.headings[agent]
        waypoint, beyond = self._waypoint(agent)
        to_waypoint = waypoint - position
        along = to_waypoint / max(float(np.linalg.norm(to_waypoint)), _EPSILON)
        speed = corner_speed(to_waypoint, beyond - waypoint)
        if self.env.robot.name != "ant":  # it can only push along its axis: it turns towards the waypoint, then goes
            speed *= abs(np.cos(heading) * along[0] + np.sin(heading) * along[1])
        wanted = shield(speed * along, position, *self._barriers(agent))
        local = (
            np.array([[np.cos(heading), np.sin(heading)], [-np.sin(heading), np.cos(heading)]]) @ wanted
        )  # robot frame
        direction = push(local, frame.obs[agent, _VELOCIMETER])
        if self.env.robot.name != "ant":
            return drive(self.env.robot.name, direction)
        joints, data = self.env.arena.agents[agent], self.env.arena.data
        return trot(
            data.qpos[joints.hinge_qpos],
            data.qvel[joints.hinge_dof],
            self._steps * self.env.robot.control_period,
            float(np.arctan2(direction[1], direction[0])),
        )

    def _barriers(self, agent: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What :func:`shield` keeps agent ``agent`` out of: the forbidden hazards and vases, and
        the other robots if collisions are forbidden (at half the rate: both robots give way)."""
        env, frame = self.env, self.env.frame
        forbids, footprint = env.constraint.forbids, env.robot.footprint
        parts = []
        if "hazard" in forbids:
            parts.append((env.layout.hazards, env.config.hazard_radius, SHIELD_RATE))
        if "vase" in forbids:
            parts.append((frame.vases, VASE_HALF_SIZE * np.sqrt(2.0) + footprint, SHIELD_RATE))
        if env.constraint.collisions:
            parts.append((np.delete(frame.positions, agent, axis=0), env.collision_distance, SHIELD_RATE / 2))
        if not parts:
            return np.zeros((0, 2)), np.zeros(0), np.zeros(0)
        centres = np.concatenate([c for c, _, _ in parts])
        edges = np.concatenate([np.full(len(c), edge + SHIELD_MARGIN) for c, edge, _ in parts])
        rates = np.concatenate([np.full(len(c), rate) for c, _, rate in parts])
        return centres, edges, rates

    def _waypoint(self, agent: int) -> tuple[np.ndarray, np.ndarray]:
        """The point agent ``agent`` heads for now and the one after it (:func:`first_waypoint`);
        the first is remembered for the next step."""
        frame, graph = self.env.frame, self._current_graph()
        goal = frame.goals[agent]
        kept = self._routes.get(agent)
        if kept is None or not np.array_equal(kept[0], goal):
            kept = self._routes[agent] = (goal.copy(), graph.to_goal(goal))
        position = frame.positions[agent]
        ahead_of_it = frame.positions[:agent]  # the robots it gives way to (see the class docstring)
        movers = ahead_of_it[np.linalg.norm(ahead_of_it - position, axis=1) < self._clearance + MOVER_HORIZON]
        waypoint, beyond = first_waypoint(
            position, goal, graph, kept[1], movers, np.full(len(movers), self._clearance), self._waypoints.get(agent)
        )
        self._waypoints[agent] = waypoint
        return waypoint, beyond

    def _current_graph(self) -> VisibilityGraph:
        """The visibility graph of the fixed discs, rebuilt when a forbidden vase has moved."""
        vases = self.env.frame.vases if "vase" in self.env.constraint.forbids else np.zeros((0, 2))
        if self._graph is None or (len(vases) and np.abs(vases - self._planned_vases).max() > VASE_MOVED):
            self._graph = VisibilityGraph(*fixed_discs(self.env), self._bound)
            self._planned_vases = vases.copy()
            self._routes.clear()
        return self._graph
