"""Team avoidance: robots that meet each other get past without touching and without deadlock.

The layered controller (thesis 2.4-2.5) treats another robot as a still circle; two
robots doing so head-on mirror each other exactly and meet in the middle.  Here the
other robots are handled as what they are, agents that move and that avoid too:

* Reciprocal velocity obstacles (J. van den Berg, M. Lin, D. Manocha, "Reciprocal
  Velocity Obstacles for Real-Time Multi-Agent Navigation", ICRA 2008).  Robot A,
  at p_A with velocity v_A, and robot B, at p_B with v_B, collide within time t when
  the ray  p_A + (2 v' - v_A - v_B) t  enters the disc of radius r_A + r_B round p_B
  (the RVO of section IV: each robot takes half of the effort, so a velocity v' is
  judged by 2 v' - v_A against B's velocity v_B).  Among sampled velocities v' (their
  section VI) each robot picks the one of least

      penalty(v') = w / tc(v') + || v_pref - v' ||                              (RVO eq. 9)

  where tc is the time to the first collision with any neighbour and v_pref the
  velocity the layered controller wants (its heading theta_ref and speed V).
  Still obstacles near the robot are velocity obstacles too (not reciprocal: the
  full v', not 2 v' - v_A), so that dodging a robot does not run into a wall.
* Hybrid reciprocal velocity obstacles (J. Snape, J. van den Berg, S. J. Guy,
  D. Manocha, "The Hybrid Reciprocal Velocity Obstacle", IEEE T-RO 27(4), 2011) break
  the symmetry RVO leaves: two robots that both dodge to the same side of each other
  ("reciprocal dances", their section III) meet again.  The HRVO is the RVO with one
  side replaced by the VO's (their section IV-A, apex where the RVO's side meets the
  VO's): on the side A passes B on, a velocity is judged reciprocally (2 v' - v_A
  against v_B); across the line of centres, as if A alone dodged (v' against v_B).
  The side is the one the velocities lean to, det(p_B - p_A, v_A - v_B) > 0: left,
  which B computes the same from its side; when the lean is small (head-on, both
  standing) a rule of the road decides: both pass on the right (passing_sides).
  A small extra cost of turning left of v_pref keeps the dodge itself to the right.
* A deadlock rule (giving_way_to): two robots that have both stood, close together,
  for DEADLOCK_S are held by each other's obstacle; the higher id backs off along the
  line between them while the lower id passes.  And a robot held for longer than its
  patience (longer for more lower ids near it) pushes on with a smaller margin.
* The last guard (closing_speed_limit_mm_s): the speed along the heading is limited
  so that no neighbour's gap closes in less than REACTION_S (vision delay, frame and
  motor ramp), instead of one brake distance.
* The differential drive follows the holonomic v' as in J. Snape, J. van den Berg,
  S. Guy, D. Manocha, "Smooth and collision-free navigation for multiple robots under
  differential-drive constraints" (IROS 2010): the heading error to v' is the
  reference orientation theta_ref of motion control (2.21-2.22), the speed |v'|
  cos(theta_ref), none when v' lies more than a right angle off; the error this
  leaves, and the vision delay, are covered by enlarging every radius by a margin.

Pure: the decision depends only on the arguments.  With no other robot in view the
wrapped navigator's decision is returned untouched, so a single robot drives exactly
as the thesis's controller does.
"""
from __future__ import annotations

import functools
import math

import numpy as np

from .controller import Decision, NavigatorState
from .motion_control import wheel_speeds
from .params import ControllerParams
from .perception import Neighbour, Perception

# Added to the sum of two robots' radii: tracking error of the unicycle (Snape 2010),
# the vision delay (100 ms at 130 mm/s is 13 mm each) and pose noise.
SAFETY_MARGIN_MM = 30.0
# Added to the robot's radius against still obstacle points.
STATIC_MARGIN_MM = 15.0
RECIPROCAL_SPEED_MM_S = 30.0    # a neighbour this fast or faster takes half of the effort (RVO); a still one none
# The last guard (closing_speed_limit_mm_s): close on a neighbour no faster than the gap
# beyond CONTACT_FLOOR_MM (body to body) shrinks in REACTION_S: a vision delay (100 ms),
# a frame (100 ms) and the motors' ramp down from top speed take about that long.
CONTACT_FLOOR_MM = 10.0
REACTION_S = 0.5
WEDGED_TC_S = 0.05              # tc of a velocity closing in on a neighbour already within the margin: at most this
NEIGHBOUR_RANGE_MM = 900.0      # robots farther than this (centre to centre) are ignored
STATIC_RANGE_MM = 300.0         # obstacle outline points farther than this are ignored
HORIZON_S = 4.0                 # collisions later than this do not count
AGGRESSIVENESS_MM = 250.0       # w of RVO eq. 9: mm/s of deviation worth 1/s of time to collision
LEFT_TURN_COST_MM_S = 25.0      # rule of the road: extra penalty per radian a velocity turns left of v_pref
# HRVO's side (passing_sides): the relative velocity must lean this far to the left of the
# line of centres for a pass on the left; less (head-on, tracker noise): keep right.
PASS_LEFT_MIN_MM_S = 15.0
TURN_COST_MM_S = 8.0            # a small cost per radian off v_pref either way: prefer small dodges
HEADINGS = 36                   # sampled directions (10 degree steps) ...
SPEED_FRACTIONS = (0.2, 0.45, 0.7, 1.0)   # ... at these fractions of the top speed, and standing still
MAX_DRIVE_ERROR_RAD = math.radians(75.0)  # farther off the heading than this: turn on the spot first
# Deadlock: robots that all wait for each other (a symmetric jam: eight robots meeting in
# the middle of a circle) wait for ever under RVO.  A robot held below this fraction of
# its top speed for longer than its patience pushes on, with the aggressiveness w cut to
# ASSERTIVE_FRACTION (it still dodges what is about to hit it); the patience grows with
# the number of lower-id robots near it, so one robot moves first and the others give way.
STUCK_SPEED_FRACTION = 0.25
PATIENCE_S = 1.5
# Only the lower-id robots this near (centre to centre) count: those in the same jam. With all
# of an 11-robot circle counted, the last robots waited 15 s and were judged trapped.
JAM_RANGE_MM = 500.0
ASSERTIVE_FRACTION = 0.15
# A robot that waits behind one that stands still (parked on its own target) sees going
# round it cost as much as waiting (RVO eq. 9 is local); out of patience, standing still
# costs this much more per unit of top speed not used, so it goes round.
IMPATIENCE_MM_S = 150.0
ASSERTIVE_MARGIN_MM = 15.0      # ... and squeezes through where the full margin leaves no gap
# A robot parked on its target has nothing to lose by stepping aside: it is this many
# times as wary of the robots coming its way, so it makes room before they have to stop.
PARKED_WARINESS = 3.0
# The deadlock rule (giving_way_to): both robots slower than this ...
STILL_MM_S = 20.0
DEADLOCK_GAP_MM = 60.0          # ... and nearer than this (body to body) ...
DEADLOCK_S = 1.5                # ... for this long: the higher id gives way ...
YIELD_S = 2.0                   # ... backing off for this long ...
YIELD_SPEED_FRACTION = 0.45     # ... at this fraction of the top speed
RETREAT_COST = 0.5              # extra penalty per mm/s of a velocity's component away from v_pref


def patience_s(perception: Perception) -> float:
    """How long this robot waits in a jam before pushing on: priority by id (lowest first)."""
    ahead = sum(1 for n in perception.neighbours
                if n.id and n.id < perception.robot_id
                and math.hypot(n.x_mm - perception.robot_xy_mm[0], n.y_mm - perception.robot_xy_mm[1])
                <= JAM_RANGE_MM)
    return PATIENCE_S * (1 + ahead)


def giving_way_to(perception: Perception, v_pref: np.ndarray, memory: dict, dt_s: float,
                  now_s: float) -> "Neighbour | None":
    """The neighbour this robot backs away from now (the deadlock rule), or None.

    Two robots that have both stood (tracker speed under STILL_MM_S) within
    DEADLOCK_GAP_MM of each other for DEADLOCK_S, while this one wants to go towards
    the other (v_pref), are deadlocked: neither velocity obstacle lets either move.
    The higher id gives way: for YIELD_S it backs off along the line between them
    (still avoiding everything else), and the lower id, seeing it leave, passes.  Both
    judge the same speeds and the same gap, so they agree on the deadlock; the ids
    say who moves.  Robots parked side by side (no wish) are left alone.
    """
    me = perception.robot_xy_mm
    still_me = math.hypot(*perception.robot_velocity_mm_s) < STILL_MM_S
    before, deadlocked = memory["deadlocked_s"], {}
    for n in perception.neighbours:
        dx, dy = n.x_mm - me[0], n.y_mm - me[1]
        gap_mm = math.hypot(dx, dy) - perception.robot_radius_mm - n.radius_mm
        wants_through = v_pref[0] * dx + v_pref[1] * dy > 0.0
        if (n.id and still_me and wants_through and gap_mm < DEADLOCK_GAP_MM
                and math.hypot(n.vx_mm_s, n.vy_mm_s) < STILL_MM_S):
            deadlocked[n.id] = before.get(n.id, 0.0) + dt_s
    memory["deadlocked_s"] = deadlocked
    if now_s >= memory["yield_until_s"]:
        lower = [rid for rid, t in deadlocked.items() if rid < perception.robot_id and t >= DEADLOCK_S]
        if lower:
            memory["yield_to"], memory["yield_until_s"] = min(lower), now_s + YIELD_S
            deadlocked.clear()
    if now_s < memory["yield_until_s"]:
        return next((n for n in perception.neighbours if n.id == memory["yield_to"]), None)
    return None


def with_team_avoidance(navigator):
    """The navigator, with other robots avoided by reciprocal velocity obstacles."""

    @functools.wraps(navigator)
    def navigate(perception: Perception, params: ControllerParams, state: NavigatorState, now_s: float) -> Decision:
        if not perception.neighbours:
            return navigator(perception, params, state, now_s)
        memory = state.memory.setdefault("team", {"stuck_s": 0.0, "last_s": now_s, "deadlocked_s": {},
                                                  "yield_to": 0, "yield_until_s": -math.inf})
        dt_s = min(max(now_s - memory["last_s"], 0.0), 1.0)
        memory["last_s"] = now_s
        base = navigator(perception.without_neighbours(), params, state, now_s)
        decision = avoid(perception, params, base, assertive=memory["stuck_s"] > patience_s(perception),
                         yield_from=giving_way_to(perception, preferred_velocity(perception, base), memory,
                                                  dt_s, now_s))
        # Waiting while the controller wants to drive: a jam, which the robots of
        # highest priority (lowest id) leave first (patience_s).
        held = base.ctrl == "drive" and abs(decision.trace["v_mm_s"]) < STUCK_SPEED_FRACTION * params.max_speed_mm_s
        memory["stuck_s"] = memory["stuck_s"] + dt_s if held else max(0.0, memory["stuck_s"] - 2.0 * dt_s)
        return decision

    navigate.team_avoidance = True
    return navigate


def preferred_velocity(perception: Perception, decision: Decision) -> np.ndarray:
    """v_pref: the layered controller's wish as a field-frame velocity (heading + theta_ref, speed V).

    A navigator that knows where it wants to go (hybrid: the bearing of its sub-goal) says
    so in ``Decision.wish_bearing_rad``; theta_ref saturates at 90 degrees (2.15), and a v_pref
    square to the heading while the sub-goal lies behind sends the robot sideways.
    """
    if decision.ctrl != "drive":
        return np.zeros(2)
    v = float(decision.trace.get("v_mm_s", 0.0))
    bearing = decision.wish_bearing_rad
    if bearing is None:
        bearing = decision.trace.get("theta_ref_rad", 0.0)
    heading = perception.robot_theta_rad + float(bearing)
    return np.array([v * math.cos(heading), v * math.sin(heading)])


def candidate_velocities(v_pref: np.ndarray, top_speed_mm_s: float) -> np.ndarray:
    """The sampled velocities (RVO section VI): v_pref itself, standing still and a polar grid."""
    angles = np.arange(HEADINGS) * (2.0 * math.pi / HEADINGS)
    speeds = np.asarray(SPEED_FRACTIONS) * top_speed_mm_s
    grid = np.stack([np.outer(speeds, np.cos(angles)).ravel(), np.outer(speeds, np.sin(angles)).ravel()], axis=1)
    return np.vstack([v_pref[None, :], np.zeros((1, 2)), grid])


def passing_sides(relative_xy: np.ndarray, relative_v: np.ndarray) -> np.ndarray:
    """+1 where this robot passes the neighbour on the left, -1 on the right (HRVO's side).

    Snape et al. 2011 (section IV-A) take the side the velocities already lean to: A
    passes B on the left when v_A - v_B points left of the line from A to B, i.e.
    det(p_B - p_A, v_A - v_B) > 0.  B computes det(p_A - p_B, v_B - v_A), the same
    number, so the two agree without talking.  Near zero (head-on, or both standing in
    a jam) the sign is noise; there the rule of the road decides: both pass on the
    right unless the lean to the left is at least PASS_LEFT_MIN_MM_S.
    """
    distance = np.maximum(np.hypot(*relative_xy.T), 1e-9)
    lateral_mm_s = (relative_xy[:, 0] * relative_v[:, 1] - relative_xy[:, 1] * relative_v[:, 0]) / distance
    return np.where(lateral_mm_s > PASS_LEFT_MIN_MM_S, 1.0, -1.0)


def time_to_collision(relative_xy: np.ndarray, relative_v: np.ndarray, radius_mm: np.ndarray) -> np.ndarray:
    """Earliest t >= 0 with |relative_xy + relative_v t| <= radius; inf if never.

    relative_xy (M, 2): the other's position minus ours; relative_v (K, M, 2): our
    velocity relative to it; radius (M,).  Already overlapping: 0 when closing in,
    inf when separating (moving apart is the way out, and must not be forbidden).
    """
    p = -relative_xy[None, :, :]                       # our position relative to the other
    a = np.einsum("kmi,kmi->km", relative_v, relative_v)
    b = 2.0 * np.einsum("kmi,kmi->km", p, relative_v)
    c = np.einsum("kmi,kmi->km", p, p) - radius_mm[None, :] ** 2
    discriminant = b * b - 4.0 * a * c
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (-b - np.sqrt(np.maximum(discriminant, 0.0))) / (2.0 * a)
    t = np.where((discriminant < 0.0) | (a <= 1e-12) | (t < 0.0), np.inf, t)
    inside = c <= 0.0
    return np.where(inside, np.where(b < 0.0, 0.0, np.inf), t)


def time_to_edge(me: np.ndarray, candidates: np.ndarray, half_mm: tuple[float, float], inset_mm: float) -> np.ndarray:
    """When each candidate velocity takes the robot's body to the field's edge (inf: never);
    0 for a velocity that goes further out from beyond the edge."""
    t = np.full(len(candidates), np.inf)
    for axis in (0, 1):
        limit = half_mm[axis] - inset_mm
        v = candidates[:, axis]
        with np.errstate(divide="ignore", invalid="ignore"):
            out = np.where(v > 0, (limit - me[axis]) / v, np.where(v < 0, (-limit - me[axis]) / v, np.inf))
        t = np.minimum(t, np.maximum(out, 0.0))
    return t


def _executed(perception: Perception, candidates: np.ndarray) -> np.ndarray:
    """The velocity the body moves with while it follows each candidate (_drive_along): along
    its heading at |v'| cos(error), none while it turns on the spot."""
    theta = perception.robot_theta_rad
    error = np.arctan2(candidates[:, 1], candidates[:, 0]) - theta
    error = (error + math.pi) % (2.0 * math.pi) - math.pi
    speed = np.hypot(*candidates.T) * np.cos(error) * (np.abs(error) <= MAX_DRIVE_ERROR_RAD)
    return np.stack([speed * math.cos(theta), speed * math.sin(theta)], axis=1)


def _within_margin(tc_s: np.ndarray, relative_xy: np.ndarray, relative_v: np.ndarray, touch_mm: np.ndarray,
                   inside: np.ndarray) -> np.ndarray:
    """tc against neighbours already nearer than touch + margin, ranked by the time to touch.

    Inside the enlarged disc every velocity that closes in at all scores tc = 0; a robot
    wedged between two or three neighbours then finds every candidate equally bad and
    drives on along v_pref into one of them. There tc becomes WEDGED_TC_S t / (t + 1 s),
    t the time to touch (gap / closing speed): still far worse than any velocity that
    opens the gap, but closing in slowly on one beats closing in fast on another.
    """
    if not inside.any():
        return tc_s
    touch_s = time_to_collision(relative_xy[inside], relative_v[:, inside], touch_mm[inside])
    with np.errstate(invalid="ignore"):
        squashed = WEDGED_TC_S * np.where(np.isinf(touch_s), 1.0, touch_s / (touch_s + 1.0))
    out = tc_s.copy()
    out[:, inside] = np.where(tc_s[:, inside] == 0.0, squashed, tc_s[:, inside])
    return out


def avoid(perception: Perception, params: ControllerParams, base: Decision, *, assertive: bool = False,
          yield_from: Neighbour | None = None) -> Decision:
    """The base decision, changed so the robot keeps clear of the other robots (RVO, module doc);
    ``yield_from``: the neighbour to back away from instead (the deadlock rule, giving_way_to)."""
    me = np.asarray(perception.robot_xy_mm, dtype=float)
    v_me = np.asarray(perception.robot_velocity_mm_s, dtype=float)
    v_pref = preferred_velocity(perception, base)
    if yield_from is not None:
        away = me - np.array([yield_from.x_mm, yield_from.y_mm])
        v_pref = YIELD_SPEED_FRACTION * params.max_speed_mm_s * away / max(float(np.hypot(*away)), 1e-9)
    candidates = candidate_velocities(v_pref, params.max_speed_mm_s)

    near = [n for n in perception.neighbours if math.hypot(n.x_mm - me[0], n.y_mm - me[1]) <= NEIGHBOUR_RANGE_MM]
    tc = np.full(len(candidates), np.inf)
    if near:
        others = np.array([(n.x_mm, n.y_mm) for n in near]) - me
        v_others = np.array([(n.vx_mm_s, n.vy_mm_s) for n in near])
        margin_mm = ASSERTIVE_MARGIN_MM if assertive else SAFETY_MARGIN_MM
        touch_mm = np.array([perception.robot_radius_mm + n.radius_mm for n in near])
        radii = touch_mm + margin_mm
        # RVO (van den Berg 2008, definition 5): 2 v' - v_A against v_B, i.e. each takes half of
        # the effort; but a neighbour that stands (turning on the spot, held in a jam) takes
        # none, and against it v' itself counts (a plain velocity obstacle).
        share = np.clip(np.hypot(*v_others.T) / RECIPROCAL_SPEED_MM_S, 0.0, 1.0)
        reciprocal = (candidates[:, None, :] + share[None, :, None] * (candidates - v_me)[:, None, :]
                      - v_others[None, :, :])
        plain = candidates[:, None, :] - v_others[None, :, :]
        # HRVO (Snape et al. 2011, section IV): on the side this robot passes the other on
        # (passing_sides) the RVO's leg bounds the obstacle, on the other side the VO's: a
        # velocity that crosses over to the other side is judged as if this robot alone
        # dodged, so both robots keep to the side they agree on.
        left_of_centre = (others[None, :, 0] * reciprocal[..., 1] - others[None, :, 1] * reciprocal[..., 0]) > 0.0
        sides = passing_sides(others, v_me[None, :] - v_others)
        on_own_side = left_of_centre == (sides > 0.0)[None, :]
        tc_each = np.where(on_own_side, time_to_collision(others, reciprocal, radii),
                           time_to_collision(others, plain, radii))
        # Within the margin each robot takes all of the effort (a plain velocity obstacle:
        # there 2 v' - v_A counts standing still as backing off, which it is not), and a
        # velocity counts as the body will move on it (_executed): no margin is left for
        # the unicycle's tracking error.
        full = _executed(perception, candidates)[:, None, :] - v_others[None, :, :]
        tc_each = _within_margin(tc_each, others, full, touch_mm, np.hypot(*others.T) < radii)
        tc = np.minimum(tc, tc_each.min(axis=1))
    points = perception.without_neighbours().sense_points(STATIC_RANGE_MM, math.pi)
    if len(points.x_mm):
        walls = np.stack([points.x_mm, points.y_mm], axis=1) - me
        radii = np.full(len(walls), perception.robot_radius_mm + STATIC_MARGIN_MM)
        relative = np.broadcast_to(candidates[:, None, :], (len(candidates), len(walls), 2))
        tc = np.minimum(tc, time_to_collision(walls, relative, radii).min(axis=1))
    if perception.field_half_mm is not None:
        tc = np.minimum(tc, time_to_edge(me, candidates, perception.field_half_mm,
                                         perception.robot_radius_mm + STATIC_MARGIN_MM))
    tc = np.where(tc > HORIZON_S, np.inf, tc)

    w_mm = AGGRESSIVENESS_MM * (ASSERTIVE_FRACTION if assertive else PARKED_WARINESS if base.ctrl == "stop" else 1.0)
    penalty = w_mm / np.maximum(tc, 1e-3) + np.hypot(*(candidates - v_pref).T)
    # Leftward dodges cost a little more than rightward ones (module doc: the dodge itself keeps right).
    reference = math.atan2(v_pref[1], v_pref[0]) if np.any(v_pref) else perception.robot_theta_rad
    turn = np.arctan2(candidates[:, 1], candidates[:, 0]) - reference
    turn = (turn + math.pi) % (2.0 * math.pi) - math.pi
    moving = np.hypot(*candidates.T) > 1e-6
    penalty += moving * (TURN_COST_MM_S * np.abs(turn) + LEFT_TURN_COST_MM_S * np.maximum(turn, 0.0))
    # Backing away from where it wants to go costs extra: a robot that gives way to one of
    # higher priority steps aside (keeping right) instead of being herded back for metres.
    if np.any(v_pref):
        heading_pref = v_pref / np.hypot(*v_pref)
        penalty += RETREAT_COST * np.maximum(0.0, -(candidates @ heading_pref))
    if assertive:
        penalty += IMPATIENCE_MM_S * (1.0 - np.hypot(*candidates.T) / params.max_speed_mm_s)
    best = candidates[int(np.argmin(penalty))]
    return _drive_along(perception, params, base, best, float(tc[int(np.argmin(penalty))]))


def closing_speed_limit_mm_s(perception: Perception) -> float:
    """The fastest the robot may drive along its heading without closing on a neighbour
    faster than (gap - CONTACT_FLOOR_MM) / REACTION_S (inf: no neighbour limits it).

    The last guard: the velocity obstacles judge the velocity the unicycle is asked for,
    on poses one vision delay old, and a command takes a frame and the motors' ramp to
    take effect; within a few cm that tracking error and that delay are all that is
    left.  Limiting the closing speed by the gap (time to touch at least REACTION_S)
    slows the robot gradually instead of at one brake distance, where which robot of
    a jam is stopped changed with every millimetre of the threshold."""
    x, y = perception.robot_xy_mm
    hx, hy = math.cos(perception.robot_theta_rad), math.sin(perception.robot_theta_rad)
    limit = math.inf
    for n in perception.neighbours:
        dx, dy = n.x_mm - x, n.y_mm - y
        distance = math.hypot(dx, dy)
        if distance > NEIGHBOUR_RANGE_MM or distance < 1e-9:
            continue
        ux, uy = dx / distance, dy / distance
        towards = hx * ux + hy * uy                  # closing speed per mm/s driven along the heading
        if towards <= 0.0:
            continue
        gap_mm = distance - perception.robot_radius_mm - n.radius_mm
        allowed_mm_s = max(0.0, gap_mm - CONTACT_FLOOR_MM) / REACTION_S + (n.vx_mm_s * ux + n.vy_mm_s * uy)
        limit = min(limit, max(0.0, allowed_mm_s / towards))
    return limit


def _drive_along(perception: Perception, params: ControllerParams, base: Decision, velocity: np.ndarray,
                 tc_s: float) -> Decision:
    """Wheel references that make the unicycle follow a field-frame velocity (Snape 2010; 2.21-2.22)."""
    trace = dict(base.trace)
    trace["variant"] = f"{trace.get('variant', '')}+team"
    speed = float(np.hypot(*velocity))
    if speed < 1e-6:
        trace.update(v_mm_s=0.0, vl_mm_s=0.0, vr_mm_s=0.0)
        return Decision(0.0, 0.0, "stop" if base.ctrl == "stop" else "drive", trace)
    error = math.atan2(velocity[1], velocity[0]) - perception.robot_theta_rad
    error = (error + math.pi) % (2.0 * math.pi) - math.pi
    v = speed * math.cos(error) if abs(error) <= MAX_DRIVE_ERROR_RAD else 0.0
    v = min(v, closing_speed_limit_mm_s(perception)) if v > 0.0 else v
    vl, vr = wheel_speeds(v, error, params)
    trace.update(theta_ref_rad=error, v_mm_s=v, vl_mm_s=vl, vr_mm_s=vr)
    return Decision(vl, vr, "drive", trace)
