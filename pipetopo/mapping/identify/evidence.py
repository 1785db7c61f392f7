"""The evidence of a visit: exit alignment, pose prediction and the likelihood terms.

Pure functions of the state records (:mod:`.state`), the visit's observation and the
``identify`` configuration. Log-likelihoods are natural logs, each a ratio against "a new node".
Headings in degrees (map frame unless a name says otherwise), positions in metres.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from pipetopo.angles import wrap180, wrap360
from pipetopo.config import IdentifyConfig
from pipetopo.mapping.identify.committed import CommittedMap, edge_of, node_of
from pipetopo.mapping.identify.state import NO_PIPE, Context, Hypothesis, NodeState
from pipetopo.mapping.observe import VisitObservation

__all__ = [
    "LOG_SQRT_2PI",
    "align_exits",
    "appearance_llr",
    "context",
    "departure_choices",
    "drift_now",
    "first_context",
    "gauss_llr",
    "hidden",
    "match",
    "nearest_exit",
    "position_llr",
    "rightmost_unexplored",
    "rotate",
    "wide_hidden_choices",
]

LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


def gauss_llr(residual: float, sigma: float, spread: float) -> float:
    """log N(residual; 0, sigma) - log(1 / spread): evidence of a residual against a uniform."""
    return math.log(spread / sigma) - LOG_SQRT_2PI - 0.5 * (residual / sigma) ** 2


def match(
    observed: Sequence[float],
    stored: Sequence[float],
    rotation: float,
    tolerance: float,
    last: frozenset[int] | set[int] = frozenset(),
) -> list[tuple[int, int, float]]:
    """Greedy one-to-one matching of rotated observed exits to stored ones (smallest first).

    Stored exits in ``last`` are matched only after every other (exits no visit saw: one seen
    beside them should take the seen one).

    Returns (observed index, stored index, residual deg) sorted by observed index.
    """
    pairs = []
    for i, o in enumerate(observed):
        turned = o + rotation
        for j, s in enumerate(stored):
            # wrap180 written out (every candidate's alignment runs this): the same bits.
            r = (s - turned + 180.0) % 360.0 - 180.0
            if -tolerance <= r <= tolerance:
                pairs.append((abs(r), i, j, r))
    if last:
        pairs.sort(key=lambda p: (p[2] in last, p))
    else:
        pairs.sort()
    used_i: set[int] = set()
    used_j: set[int] = set()
    chosen = []
    for _, i, j, r in pairs:
        if i in used_i or j in used_j:
            continue
        used_i.add(i)
        used_j.add(j)
        chosen.append((i, j, r))
    chosen.sort()
    return chosen


def _anchors(
    observed: Sequence[float],
    stored: Sequence[float],
    prior_deg: float | None,
    prior_sigma_deg: float,
    tolerance: float,
) -> list[float]:
    """Rotations (deg) to start the alignment from."""
    if prior_deg is None:
        return [wrap180(s - o) for o in observed for s in stored] or [0.0]
    anchors = [prior_deg]
    near, apart = 3.0 * prior_sigma_deg, 0.5 * tolerance
    # Exit pairs near the prior give the rotation when the drift estimate is off.
    for o in observed:
        for s in stored:
            rot = wrap180(s - o)
            if apart < abs(wrap180(rot - prior_deg)) <= near:
                anchors.append(rot)
    return anchors


def align_exits(
    observed: Sequence[float],
    stored: Sequence[float],
    prior_deg: float | None,
    prior_sigma_deg: float,
    config: IdentifyConfig,
    stored_seen: Sequence[int] = (),
) -> tuple[float, list[tuple[int, int, float]], float, float]:
    """Best rotation of the observed exits onto a node's, and the evidence of the fit.

    Parameters
    ----------
    observed, stored
        Exit headings (deg): the visit's (map frame) and the node's.
    prior_deg, prior_sigma_deg
        Expected rotation (deg) and its standard deviation, or None when the rotation is free
        (no IMU and no appearance heading).
    config
        Identification settings (``exit_sigma_deg``, ``exit_match_tolerance_deg``,
        ``exit_miss_log_likelihood``, ``unseen_exit_miss_log_likelihood``).
    stored_seen
        Per stored exit, how many visits saw it (:attr:`.NodeState.exit_seen`); an unmatched
        one no visit saw (an exit known from a drive only, e.g. the second pipe of a pair seen
        as one dip) costs ``unseen_exit_miss_log_likelihood``. Empty: every exit was seen.

    Returns
    -------
    (rotation_deg, pairs, exits_llr, rotation_llr)
        ``pairs`` as (observed index, stored index, residual deg) after the rotation.
    """
    sigma = config.exit_sigma_deg
    tolerance = config.exit_match_tolerance_deg
    best: tuple[float, list[tuple[int, int, float]], float, float] | None = None
    per_exit = math.log(config.exit_chance_spread_deg / sigma) - LOG_SQRT_2PI
    unseen = {j for j, n in enumerate(stored_seen) if n == 0}
    for anchor in _anchors(observed, stored, prior_deg, prior_sigma_deg, tolerance):
        pairs = match(observed, stored, anchor, tolerance, unseen)
        rotation = anchor
        if pairs:
            # Refine: the mean residual, pulled towards the prior by its weight.
            weight_data = len(pairs) / sigma**2
            mean_residual = sum(r for _, _, r in pairs) / len(pairs)
            if prior_deg is not None:
                weight_prior = 1.0 / prior_sigma_deg**2
                shift_to_prior = wrap180(prior_deg - anchor)
                delta = (weight_data * mean_residual + weight_prior * shift_to_prior) / (
                    weight_data + weight_prior
                )
            else:
                delta = mean_residual
            rotation = wrap180(anchor + delta)
            pairs = match(observed, stored, rotation, tolerance, unseen)
        unmatched = len(observed) + len(stored) - 2 * len(pairs)
        exits_llr = sum(per_exit - 0.5 * (r / sigma) ** 2 for _, _, r in pairs)
        if unseen:
            # Not seeing again an exit no visit ever saw is what to expect: it costs less.
            missed_unseen = len(unseen - {j for _, j, _ in pairs})
            unmatched -= missed_unseen
            exits_llr += missed_unseen * config.unseen_exit_miss_log_likelihood
        exits_llr += unmatched * config.exit_miss_log_likelihood
        if prior_deg is not None:
            rotation_llr = gauss_llr(
                wrap180(rotation - prior_deg), prior_sigma_deg, config.exit_chance_spread_deg
            )
        else:
            # A free rotation costs one exit's worth of evidence (one fitted parameter).
            rotation_llr = -per_exit if pairs else 0.0
        if best is None or exits_llr + rotation_llr > best[2] + best[3] + 1e-9:
            best = (rotation, pairs, exits_llr, rotation_llr)
    assert best is not None
    return best


def nearest_exit(headings: Sequence[float], heading: float, tolerance: float) -> int | None:
    """Index of the heading (deg) nearest ``heading`` within ``tolerance`` (deg), or None."""
    best, best_error = None, tolerance
    for k, h in enumerate(headings):
        error = abs(wrap180(h - heading))
        if error <= best_error:
            best, best_error = k, error
    return best


def driven_since_last_visit(o: VisitObservation, node: NodeState) -> float:
    """The path (m) the robot drove from ``node``'s last visit to visit ``o`` (wheel odometry);
    inf where either has none."""
    if o.odometry_m is None or math.isnan(node.odometry_m):
        return math.inf
    return max(0.0, o.odometry_m - node.odometry_m)


def hidden(choice: int) -> int:
    """The exit beside which a departure choice ``-2 - k`` supposes a hidden pipe (k)."""
    return -2 - choice


def rightmost_unexplored(node: NodeState, entry_exit: int | None) -> int | None:
    """The thesis rule's choice: first unexplored exit counter-clockwise from the entry pipe."""
    exits = node.exits_deg
    if not exits:
        return None
    entry_heading = exits[entry_exit] if entry_exit is not None else 0.0
    order = sorted(range(len(exits)), key=lambda k: wrap360(exits[k] - entry_heading - 1e-9))
    for k in order:
        if node.exit_pipe[k] == NO_PIPE and k != entry_exit:
            return k
    return entry_exit


def drift_now(h: Hypothesis, o: VisitObservation) -> float:
    """The heading correction at this visit (deg)."""
    c = h.drift_deg
    if o.time_s is not None and not math.isnan(h.time_s):
        # The correction follows the estimated drift rate continuously (never jumps), so
        # the nodes stored just before stay consistent with the current frame.
        c -= h.drift_rate * max(0.0, o.time_s - h.time_s)
    return c


def rotate(vector: tuple[float, float], degrees: float) -> tuple[float, float]:
    """A 2-D vector turned counter-clockwise by ``degrees``."""
    cos_c, sin_c = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    dx, dy = vector
    return cos_c * dx - sin_c * dy, sin_c * dx + cos_c * dy


def _last_arrival(h: Hypothesis) -> int | None:
    for step in reversed(h.pending):
        return step.decision.arrival_exit
    return None


def departure_choices(
    base: CommittedMap, h: Hypothesis, o: VisitObservation, config: IdentifyConfig
) -> list[tuple[int | None, float]]:
    """Exits the robot may have left by, with log priors (0 for the most likely).

    With an IMU: every exit within ``departure_tolerance_deg`` of the travel heading on
    leaving, by a Gaussian of ``departure_sigma_deg``; None when none fits (an undetected
    exit). Without: every exit, the thesis rule's choice favoured when so configured.
    """
    a = node_of(base, h, h.node)
    if o.leave_heading_deg is not None:
        leave = o.leave_heading_deg + drift_now(h, o)
        near = [(k, abs(wrap180(e - leave))) for k, e in enumerate(a.exits_deg)]
        near = [(k, r) for k, r in near if r <= config.departure_tolerance_deg]
        if not near:
            return [(None, 0.0)]
        best = min(r for _, r in near)
        return [(k, -0.5 * ((r**2 - best**2) / config.departure_sigma_deg**2)) for k, r in near]
    if o.has_imu or o.index == 0:
        return [(None, 0.0)]
    n = len(a.exit_cos)
    if n == 0:
        return [(None, 0.0)]
    if not config.rightmost_prior_without_imu or n == 1:
        return [(k, -math.log(n)) for k in range(n)]
    favourite = rightmost_unexplored(a, _last_arrival(h))
    return [(k, math.log(0.5) if k == favourite else math.log(0.5 / (n - 1))) for k in range(n)]


def wide_hidden_choices(
    base: CommittedMap,
    h: Hypothesis,
    o: VisitObservation,
    choices: Sequence[tuple[int | None, float]],
    config: IdentifyConfig,
) -> list[tuple[int, float]]:
    """A second pipe hidden beside the mapped exit left by, when its dip looked wide.

    A dip wider than ``hidden_pipe_wide_deg`` at the previous visit holds two pipe mouths
    several times more often than a narrow one (docs/exits_large.md): the departure by the
    pipe beside the mapped one is then a choice like the others, with log prior
    ``hidden_pipe_wide_log_prior`` added to the exit's, tried whatever the other candidates
    score. Returns (``-2 - k``, log prior) for the likeliest mapped exit k, or nothing.
    """
    width = o.leave_exit_width_deg
    if width is None or width < config.hidden_pipe_wide_deg or not o.has_imu:
        return []
    mapped = [(prior, k) for k, prior in choices if k is not None and k >= 0]
    if not mapped:
        return []
    prior, k = max(mapped)
    if node_of(base, h, h.node).exit_pipe[k] == NO_PIPE:
        return []
    return [(-2 - k, prior + config.hidden_pipe_wide_log_prior)]


def context(
    base: CommittedMap,
    h: Hypothesis,
    o: VisitObservation,
    departure_choice: int | None = None,
    departure_log_prior: float = 0.0,
) -> Context:
    """What the candidates of one hypothesis share: departure exit, predicted pose.

    ``departure_choice`` is the exit left by (the search branches over the exits the travel
    heading fits, or over all of them without an IMU), with its log prior; ``hidden(k)``
    stands for a second, undetected pipe beside exit k; None for an exit no visit detected.
    """
    a = node_of(base, h, h.node)
    c = drift_now(h, o)
    departure: int | None = None
    missing_departure = None
    if departure_choice is not None and departure_choice >= 0:
        departure = departure_choice
    elif departure_choice is not None:
        missing_departure = a.exits_deg[hidden(departure_choice)]
    elif o.leave_heading_deg is not None:
        # The robot left by an exit no visit of the node detected: it is unexplored.
        missing_departure = wrap360(o.leave_heading_deg + c)
    mapped = a.exit_pipe[departure] if departure is not None else NO_PIPE
    predicted: tuple[int, int] | None = None
    if mapped != NO_PIPE:
        predicted = edge_of(base, h, mapped).other_end(a.id, departure)  # type: ignore[arg-type]
    px = py = math.nan
    disp: tuple[float, float] | None = None
    if o.displacement_m is not None:
        disp = rotate(o.displacement_m, c)
        if not math.isnan(h.x):
            px, py = h.x + disp[0], h.y + disp[1]
    if o.arrive_heading_deg is not None:
        entry_heading = o.arrive_heading_deg + 180.0 + c
    elif o.heading_deg is not None:
        entry_heading = o.heading_deg + 180.0 + c
    else:
        entry_heading = 180.0  # the visit's own frame: the body faces 0°
    exits = tuple(wrap360(e + c) for e in o.exits_deg) if o.has_imu else tuple(o.exits_deg)
    paths = {predicted[0]: 0.0} if predicted is not None else {}
    return Context(
        a=a,
        drift_deg=c,
        departure=departure,
        departure_prior=departure_log_prior,
        missing_departure=missing_departure,
        mapped=mapped,
        predicted=predicted,
        displacement=disp,
        px=px,
        py=py,
        entry_heading=entry_heading,
        exits=exits,
        paths=paths,
    )


def first_context(o: VisitObservation) -> Context:
    """The context of the mission's first visit: nothing left, nothing predicted."""
    entry = 180.0 if o.heading_deg is None else o.heading_deg + 180.0
    return Context(
        a=None,
        drift_deg=0.0,
        departure=None,
        departure_prior=0.0,
        missing_departure=None,
        mapped=NO_PIPE,
        predicted=None,
        displacement=None,
        px=0.0,
        py=0.0,
        entry_heading=entry,
        exits=tuple(o.exits_deg),
        paths={},
    )


def position_llr(
    base: CommittedMap,
    h: Hypothesis,
    o: VisitObservation,
    ctx: Context,
    node: NodeState,
    config: IdentifyConfig,
) -> tuple[float, float]:
    """(llr, distance) of the dead-reckoned position against the node's; (0, nan) if unknown."""
    if math.isnan(ctx.px) or not node.has_position:
        return 0.0, math.nan
    predicted = ctx.predicted
    if predicted is not None and predicted[0] == node.id and ctx.mapped != NO_PIPE:
        # Along a mapped pipe, compare this drive with the pipe's own mean displacement:
        # local, so untouched by the slack of loops elsewhere in the map.
        edge = edge_of(base, h, ctx.mapped)
        if edge.displacement_count and ctx.displacement is not None:
            assert ctx.a is not None
            sign = 1.0 if (edge.source == ctx.a.id and edge.source_exit == ctx.departure) else -1.0
            dx = ctx.displacement[0] - sign * edge.dx_sum / edge.displacement_count
            dy = ctx.displacement[1] - sign * edge.dy_sum / edge.displacement_count
            reach = edge.length_m if edge.length_m is not None else math.hypot(dx, dy)
            sigma = config.position_sigma_m + config.position_sigma_per_m * reach
            distance = math.hypot(dx, dy)
            llr = 2.0 * math.log(config.new_node_spread_m / sigma) - 0.5 * (distance / sigma) ** 2
            return llr, distance
    # The error between the dead-reckoned pose and the node grows with the map path between
    # them (the pose is reset to each node revisited); the path the robot drove since the
    # node's last visit bounds it where the map search did not reach.
    driven = driven_since_last_visit(o, node)
    path = ctx.paths.get(node.id, math.inf) + (o.distance_m or 0.0)
    reach = min(driven, path)
    if math.isinf(reach):
        reach = config.search_radius_m / max(config.position_sigma_per_m, 1e-9)
    sigma = config.position_sigma_m + config.position_sigma_per_m * reach
    distance = math.hypot(ctx.px - node.x, ctx.py - node.y)
    spread = config.new_node_spread_m
    llr = 2.0 * math.log(spread / sigma) - 0.5 * (distance / sigma) ** 2
    return llr, distance


def appearance_llr(score: float | None, config: IdentifyConfig) -> float:
    """Capped two-Gaussian log-likelihood ratio of an appearance similarity (0 for None).

    Capped because look-alike junctions score nearly as high as true revisits.
    """
    if score is None:
        return 0.0
    same_z = (score - config.appearance_same_mean) / config.appearance_same_sigma
    different_z = (score - config.appearance_different_mean) / config.appearance_different_sigma
    same = -0.5 * same_z**2 - math.log(config.appearance_same_sigma)
    different = -0.5 * different_z**2 - math.log(config.appearance_different_sigma)
    cap = config.appearance_cap
    return max(-cap, min(cap, same - different))
