"""The robot's route through a layout: which node it stops at, by which pipe it came and leaves.

Two ways of driving:

- :func:`exploration_route`, the thesis rule: at each stop take the right-most unexplored
  branch; turn back at a dead end, or at a junction already visited when it was reached by a
  new pipe (the robot stops there: a visit of a known node, a loop closure, then returns along
  the same pipe); when a node has no unexplored branch left, go back by the pipe it was first
  reached by; finish at the entry. Every pipe of the network is driven both ways.
- :func:`random_route`, joystick-like: mostly an unexplored exit when there is one, else
  towards the nearest unexplored pipe, with random detours; it still covers every pipe and
  returns to the entry. The mapping must not rely on the thesis rule, so simulate both.

"Right-most" is seen from the robot arriving: the exit met first turning counter-clockwise
from the pipe it arrived by (headings counter-clockwise seen from above), i.e. the sharpest
right turn.

Pure: no I/O.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import networkx as nx
import numpy as np

from pipetopo.errors import LayoutError
from pipetopo.layout import Exit, Layout, wrap_deg

RULES = ("right-most", "random")


@dataclass(frozen=True)
class RouteStep:
    """One stop of the robot: one visit.

    Attributes
    ----------
    node
        The layout node it stops at.
    arrive_via
        The pipe it arrived by (None at the start).
    leave_via
        The pipe it leaves by (None at the end).
    """

    node: str
    arrive_via: str | None
    leave_via: str | None


@dataclass(frozen=True)
class Route:
    """The whole route: its stops in order, the first and last at the entry.

    Attributes
    ----------
    steps
        One per visit.
    rule
        ``right-most`` or ``random``.
    start_heading_deg
        The robot's heading at the start (deg, world frame), before any error: along the
        entry's first exit.
    """

    steps: tuple[RouteStep, ...]
    rule: str
    start_heading_deg: float

    @property
    def nodes(self) -> tuple[str, ...]:
        """The node of every visit, in visit order."""
        return tuple(s.node for s in self.steps)

    @property
    def pipes_driven(self) -> tuple[str, ...]:
        """The pipe of every drive between visits, in order."""
        return tuple(s.leave_via for s in self.steps if s.leave_via is not None)


def _check_connected(layout: Layout, start: str) -> None:
    graph = layout.graph()
    reached = nx.node_connected_component(graph, start)
    missing = [n.id for n in layout.nodes if n.id not in reached]
    if missing:
        shown = ", ".join(missing[:8]) + (" ..." if len(missing) > 8 else "")
        raise LayoutError(f"{len(missing)} nodes cannot be reached from the entry {start}: {shown}")


def rightmost(exits: list[Exit] | tuple[Exit, ...], arrival_heading_deg: float) -> Exit:
    """The right-most of ``exits`` for a robot that arrived by the pipe at ``arrival_heading_deg``.

    Parameters
    ----------
    exits
        Candidate exits of the node (non-empty).
    arrival_heading_deg
        Direction (deg, world frame) in which the arrival pipe leaves the node; the robot
        faces the opposite way.

    Returns
    -------
    Exit
        The exit with the smallest counter-clockwise turn from the arrival pipe (an exit
        along the arrival pipe itself counts as a full turn, the last choice).
    """

    def turn(exit_: Exit) -> tuple[float, str]:
        angle = wrap_deg(exit_.heading_deg - arrival_heading_deg)
        return (angle if angle > 1e-9 else 360.0, exit_.pipe.id)

    return min(exits, key=turn)


def _start(layout: Layout, start: str | None) -> tuple[str, float]:
    node = layout.entry.id if start is None else start
    if not layout.has_node(node):
        raise LayoutError(f"the start node {node} is not in the layout")
    _check_connected(layout, node)
    return node, layout.exits(node)[0].heading_deg


def exploration_route(layout: Layout, start: str | None = None) -> Route:
    """The route by the thesis rule (right-most unexplored branch, depth first).

    Parameters
    ----------
    layout
        The network; it must be connected.
    start
        Start node; default the layout's entry. The robot starts facing along its first exit
        (lowest heading), as if it had arrived by a pipe behind it.

    Returns
    -------
    Route
        Starts and ends at ``start``; every pipe is driven exactly twice (once each way).

    Raises
    ------
    LayoutError
        If some node cannot be reached from the start.
    """
    node, facing = _start(layout, start)
    arrival_heading = wrap_deg(facing + 180.0)
    explored: set[str] = set()
    visited: set[str] = set()
    first_pipe: dict[str, str | None] = {node: None}
    arrive_via: str | None = None
    came_new = False
    steps: list[RouteStep] = []
    while True:
        # Reached a known junction by a pipe never driven before: a loop closure; turn back.
        loop_closure = came_new and node in visited
        visited.add(node)
        if loop_closure:
            leave = layout.pipe(arrive_via)  # type: ignore[arg-type]
        else:
            unexplored = [e for e in layout.exits(node) if e.pipe.id not in explored]
            if unexplored:
                leave = rightmost(unexplored, arrival_heading).pipe
            elif first_pipe[node] is not None:
                leave = layout.pipe(first_pipe[node])  # type: ignore[arg-type]
            else:
                steps.append(RouteStep(node, arrive_via, None))
                break
        steps.append(RouteStep(node, arrive_via, leave.id))
        came_new = leave.id not in explored
        explored.add(leave.id)
        nxt = leave.other_end(node)
        first_pipe.setdefault(nxt, leave.id)
        arrival_heading = leave.heading_at(nxt)
        arrive_via = leave.id
        node = nxt
    return Route(tuple(steps), "right-most", facing)


def _toward_unexplored(layout: Layout, node: str, explored: set[str]) -> str | None:
    """The first pipe of a shortest (fewest pipes) way from ``node`` to an unexplored pipe."""
    queue: deque[str] = deque([node])
    first: dict[str, str | None] = {node: None}
    while queue:
        current = queue.popleft()
        for exit_ in layout.exits(current):
            if exit_.pipe.id not in explored:
                return first[current] if first[current] is not None else exit_.pipe.id
            if exit_.to not in first:
                first[exit_.to] = first[current] if first[current] is not None else exit_.pipe.id
                queue.append(exit_.to)
    return None


def _toward(layout: Layout, node: str, goal: str) -> str:
    """The first pipe of a shortest (fewest pipes) way from ``node`` to ``goal``."""
    queue: deque[str] = deque([node])
    first: dict[str, str | None] = {node: None}
    while queue:
        current = queue.popleft()
        for exit_ in layout.exits(current):
            if exit_.to in first:
                continue
            first[exit_.to] = first[current] if first[current] is not None else exit_.pipe.id
            if exit_.to == goal:
                return first[goal]  # type: ignore[return-value]
            queue.append(exit_.to)
    raise LayoutError(f"no way from {node} to {goal}")


def random_route(
    layout: Layout, rng: np.random.Generator, start: str | None = None, unexplored_bias: float = 0.8
) -> Route:
    """A joystick-like route that covers every pipe and returns to the start.

    At each stop: with probability ``unexplored_bias`` an unexplored exit there (uniformly),
    or, when there is none, the first pipe towards the nearest unexplored one; otherwise any
    exit (uniformly), turning back included. Once every pipe is driven, the shortest way back.

    Parameters
    ----------
    layout
        The network; it must be connected.
    rng
        The operator's whims.
    start
        Start node; default the layout's entry.
    unexplored_bias
        0 < bias <= 1.

    Returns
    -------
    Route
        Starts and ends at ``start``; covers every pipe at least once.
    """
    if not 0.0 < unexplored_bias <= 1.0:
        raise ValueError(f"unexplored_bias must be in (0, 1], got {unexplored_bias}")
    node, facing = _start(layout, start)
    explored: set[str] = set()
    arrive_via: str | None = None
    steps: list[RouteStep] = []
    total = len(layout.pipes)
    while len(explored) < total:
        exits = layout.exits(node)
        if rng.random() < unexplored_bias:
            unexplored = [e for e in exits if e.pipe.id not in explored]
            if unexplored:
                leave = unexplored[int(rng.integers(len(unexplored)))].pipe.id
            else:
                leave = _toward_unexplored(layout, node, explored)  # type: ignore[assignment]
        else:
            leave = exits[int(rng.integers(len(exits)))].pipe.id
        steps.append(RouteStep(node, arrive_via, leave))
        explored.add(leave)
        arrive_via = leave
        node = layout.pipe(leave).other_end(node)
    goal = steps[0].node
    while node != goal:
        leave = _toward(layout, node, goal)
        steps.append(RouteStep(node, arrive_via, leave))
        arrive_via = leave
        node = layout.pipe(leave).other_end(node)
    steps.append(RouteStep(node, arrive_via, None))
    return Route(tuple(steps), "random", facing)


def plan_route(
    layout: Layout,
    rule: str,
    rng: np.random.Generator,
    unexplored_bias: float = 0.8,
    start: str | None = None,
) -> Route:
    """The route of ``rule`` (``right-most`` or ``random``)."""
    if rule == "right-most":
        return exploration_route(layout, start)
    if rule == "random":
        return random_route(layout, rng, start, unexplored_bias)
    raise ValueError(f"route rule must be one of {', '.join(RULES)}, got {rule!r}")
