"""REST JSON bodies and protobuf messages to the shared dataclasses of :mod:`.types`."""

from __future__ import annotations

import json
from typing import Any, Mapping, Optional

import numpy as np

from .errors import TerritoryError
from .types import (
    BATCH_ENTRIES,
    BATCH_OUTCOMES,
    Assignment,
    Batch,
    BatchMatchError,
    BatchObservations,
    CreatedBatch,
    Cell,
    CreatedEntrant,
    CreatedMatch,
    CreatedTournament,
    CurvePoint,
    Entrant,
    Episode,
    JointActions,
    Learner,
    Match,
    Move,
    NextMatch,
    Observation,
    Outcome,
    PairingEvent,
    Pairwise,
    Policy,
    PolicyDocument,
    Preset,
    Progress,
    Replay,
    Score,
    SeatInfo,
    Solution,
    Standing,
    Standings,
    StepResult,
    Tournament,
    TournamentEvent,
    Training,
)

# ----- protobuf enum values <-> the REST words -----

ROLE_NAMES = {1: "invader", 2: "defender"}
ROLE_VALUES = {v: k for k, v in ROLE_NAMES.items()}
ACTION_NAMES = {1: "up", 2: "down", 3: "left", 4: "right", 5: "stay"}
ACTION_VALUES = {v: k for k, v in ACTION_NAMES.items()}
OUTCOME_NAMES = {1: "capture", 2: "invasion", 3: "truncated", 4: "abandoned"}
MATCH_STATUS_NAMES = {
    1: "open",
    2: "finished",
    3: "closed",
    4: "abandoned",
    5: "interrupted",
    6: "forfeited",
}
TRAINING_STATUS_NAMES = {
    1: "queued",
    2: "running",
    3: "finished",
    4: "failed",
    5: "interrupted",
    6: "cancelling",
    7: "cancelled",
}
TOURNAMENT_STATUS_NAMES = {
    1: "pending",
    2: "running",
    3: "finished",
    4: "cancelled",
    5: "failed",
    6: "cancelling",
}
SEAT_KIND_NAMES = {1: "remote", 2: "policy"}


def _name(table: dict[int, str], value: int) -> str:
    return table.get(value, "unspecified")


# ----- REST -----


def _cell(v: Any) -> Cell:
    return Cell(int(v[0]), int(v[1]))


def observation_from_json(o: dict[str, Any]) -> Observation:
    inv, dfd, ter = o["invader"], o["defender"], o["territory"]
    return Observation(
        o["role"],
        o["episode"],
        o["step"],
        Cell(inv[0], inv[1]),
        Cell(dfd[0], dfd[1]),
        Cell(ter[0], ter[1]),
        o["state_id"],
        tuple(o["legal_actions"]),
        o["done"],
    )


def step_from_json(s: dict[str, Any]) -> StepResult:
    outcome = s.get("outcome")
    actions = s["actions"]
    return StepResult(
        observation_from_json(s["observation"]),
        float(s["reward"]) + 0.0,
        s["done"],
        Outcome(outcome["kind"], outcome["distance"]) if outcome else None,
        JointActions(actions["invader"], actions["defender"]),
        tuple(s.get("timeouts") or ()),
        s["match_status"],
    )


def created_from_json(c: dict[str, Any]) -> CreatedMatch:
    return CreatedMatch(
        id=c["id"],
        tokens={role: seat["token"] for role, seat in c["seats"].items()},
        observation=observation_from_json(c["observation"]),
        observations={r: observation_from_json(o) for r, o in c["observations"].items()},
    )


def match_from_json(m: dict[str, Any]) -> Match:
    seats = {
        role: SeatInfo(
            role=role,
            kind=s["kind"],
            policy=s.get("policy"),
            policy_id=s.get("policy_id"),
            timeouts=s["timeouts"],
            consecutive_timeouts=s["consecutive_timeouts"],
            forfeited=s["forfeited"],
        )
        for role, s in m["seats"].items()
    }
    sc = m["score"]
    return Match(
        id=m["id"],
        status=m["status"],
        game_name=m["game_name"],
        game=m["game"],
        seats=seats,
        seed=m["seed"],
        move_deadline_ms=m["move_deadline_ms"],
        episode=m["episode"],
        step=m["step"],
        invader=_cell(m["invader"]),
        defender=_cell(m["defender"]),
        done=m["done"],
        score=Score(
            episodes=sc["episodes"],
            captures=sc["captures"],
            invasions=sc["invasions"],
            truncations=sc["truncations"],
            abandoned=sc["abandoned"],
            total_distance=sc["total_distance"],
            mean_distance=sc.get("mean_distance"),
        ),
        forfeited_by=m.get("forfeited_by"),
        created_at_ms=m["created_at_ms"],
        updated_at_ms=m["updated_at_ms"],
        reproducible=bool(m.get("reproducible", False)),
        draw_secret=m.get("draw_secret"),
    )


def replay_from_json(r: dict[str, Any]) -> Replay:
    return Replay(
        id=r["id"],
        game=r["game"],
        episodes=tuple(
            Episode(
                number=e["number"],
                invader_start=_cell(e["invader_start"]),
                defender_start=_cell(e["defender_start"]),
                moves=tuple(
                    Move(m["invader"], m["defender"], tuple(m.get("timeouts") or ()))
                    for m in e["moves"]
                ),
                outcome=e.get("outcome"),
                distance=e.get("distance"),
            )
            for e in r["episodes"]
        ),
    )


def policy_from_json(p: dict[str, Any]) -> Policy:
    return Policy(
        id=p["id"],
        name=p["name"],
        game=p["game"],
        role=p["role"],
        algorithm=p["algorithm"],
        reference=p["reference"],
        exploitability=p.get("exploitability"),
        hash=p["hash"],
        iterations=p["iterations"],
        seed=p["seed"],
        parameters=p.get("parameters") or {},
        created_at_ms=p["created_at_ms"],
    )


def policy_document_from_json(d: dict[str, Any]) -> PolicyDocument:
    return PolicyDocument(policy=policy_from_json(d["policy"]), document=d["document"])


def preset_from_json(p: dict[str, Any]) -> Preset:
    return Preset(name=p["name"], game=p["game"])


def solution_from_json(s: dict[str, Any]) -> Solution:
    return Solution(
        game_name=s["game_name"],
        game=s["game"],
        value=s["value"],
        invader_value=s["invader_value"],
        defender_policy=s.get("defender_policy"),
        invader_policy=s.get("invader_policy"),
        states=s["states"],
        sweeps=s["sweeps"],
        tolerance=s["tolerance"],
    )


def _learner_from_json(v: Any) -> Learner:
    if isinstance(v, str):
        return Learner(v, {})
    return Learner(v["algorithm"], v.get("params") or {})


def training_from_json(t: dict[str, Any]) -> Training:
    return Training(
        id=t["id"],
        status=t["status"],
        game=t["game"],
        defender=_learner_from_json(t["defender"]),
        invader=_learner_from_json(t["invader"]),
        iterations=t["iterations"],
        seed=t["seed"],
        done=t["done"],
        curve=tuple(
            CurvePoint(
                iteration=c["iteration"],
                mean_distance=c["mean_distance"],
                capture_rate=c["capture_rate"],
                invasion_rate=c["invasion_rate"],
                truncation_rate=c["truncation_rate"],
                defender_start=tuple(c.get("defender_start") or ()),
                invader_start=tuple(c.get("invader_start") or ()),
            )
            for c in t["curve"]
        ),
        defender_policy=t.get("defender_policy"),
        invader_policy=t.get("invader_policy"),
        error=t.get("error"),
        created_at_ms=t["created_at_ms"],
        updated_at_ms=t["updated_at_ms"],
        owner_token=t.get("owner_token"),
    )


def observation_of_match(m: Match, role: str) -> Observation:
    """The observation of seat ``role`` built from a match view (no side effect on the
    match, unlike a reset): the same fields the server's observations hold."""
    game = m.game
    width, cells = game["width"], game["width"] * game["height"]
    inv, dfd, ter = m.invader, m.defender, game["territory"]
    return Observation(
        role,
        m.episode,
        m.step,
        inv,
        dfd,
        Cell(ter[0], ter[1]),
        (inv.y * width + inv.x) * cells + dfd.y * width + dfd.x,
        tuple(game[f"{role}_actions"]),
        m.done,
    )


# ----- tournaments (REST) -----


def _standing_from_json(s: dict[str, Any]) -> Standing:
    ci = s.get("ci95")
    return Standing(
        name=s["name"],
        episodes=s["episodes"],
        mean_distance=s.get("mean_distance"),
        ci95=(ci[0], ci[1]) if ci else None,
        capture_rate=s.get("capture_rate"),
        invasion_rate=s.get("invasion_rate"),
        truncation_rate=s.get("truncation_rate"),
        timeouts=s["timeouts"],
        forfeits=s["forfeits"],
        rating=s.get("rating"),
        rating_se=s.get("rating_se"),
        exploitability=s.get("exploitability"),
    )


def _entrant_from_json(e: dict[str, Any]) -> Entrant:
    learner = e.get("learner")
    x = e.get("exploitability") or {}
    return Entrant(
        name=e["name"],
        kind=e["kind"],
        defender_policy=e.get("defender"),
        invader_policy=e.get("invader"),
        learner=_learner_from_json(learner) if learner else None,
        connected=e.get("connected"),
        defender_exploitability=x.get("defender"),
        invader_exploitability=x.get("invader"),
    )


def tournament_from_json(t: dict[str, Any]) -> Tournament:
    st, pw, pr = t["standings"], t["pairwise"], t["progress"]
    return Tournament(
        id=t["id"],
        status=t["status"],
        game_name=t["game_name"],
        game=t["game"],
        episodes=t["episodes"],
        seed=t["seed"],
        move_deadline_ms=t["move_deadline_ms"],
        grace_ms=t["grace_ms"],
        progress=Progress(pr["done"], pr["total"], pr.get("failed", 0)),
        nash_distance=t.get("nash_distance"),
        entrants=tuple(_entrant_from_json(e) for e in t["entrants"]),
        standings=Standings(
            defender=tuple(_standing_from_json(s) for s in st["defender"]),
            invader=tuple(_standing_from_json(s) for s in st["invader"]),
        ),
        pairwise=Pairwise(
            entrants=tuple(pw["entrants"]),
            mean_distance=tuple(tuple(row) for row in pw["mean_distance"]),
        ),
        error=t.get("error"),
        created_at_ms=t["created_at_ms"],
        updated_at_ms=t["updated_at_ms"],
    )


def created_tournament_from_json(c: dict[str, Any]) -> CreatedTournament:
    return CreatedTournament(
        id=c["id"],
        status=c["status"],
        entrants=tuple(CreatedEntrant(e["name"], e["kind"], e.get("token")) for e in c["entrants"]),
        owner_token=c.get("owner_token"),
    )


def assignment_from_json(a: dict[str, Any]) -> Assignment:
    return Assignment(
        tournament_id=a["tournament_id"],
        match_id=a["match_id"],
        token=a.get("token"),
        role=a["role"],
        opponent=a["opponent"],
        episodes=a["episodes"],
        move_deadline_ms=a["move_deadline_ms"],
        pairing=a["pairing"],
    )


def next_match_from_json(n: dict[str, Any]) -> NextMatch:
    a = n.get("match")
    return NextMatch(
        status=n["status"],
        entrant=n["entrant"],
        match=assignment_from_json(a) if a else None,
    )


def pairing_event_from_json(p: dict[str, Any]) -> PairingEvent:
    r = p.get("result") or {}
    episodes = r.get("episodes", 0)
    mean = None
    if episodes:
        # As the server computes it (and sends it over gRPC): sum of n * d, over episodes.
        total = 0.0
        for d, n in enumerate(r.get("distances") or ()):
            total = total + float(n) * float(d)
        mean = total / float(episodes)
    return PairingEvent(
        tournament_id=p["tournament_id"],
        pairing=p["pairing"],
        defender=p["defender"],
        invader=p["invader"],
        match_id=p.get("match_id"),
        episodes=episodes,
        mean_distance=mean,
        forfeited_by=r.get("forfeited_by"),
        error=r.get("error"),
    )


def tournament_event_from_json(event: str, data: dict[str, Any]) -> TournamentEvent:
    if event == "tournament":
        return TournamentEvent(event, tournament=tournament_from_json(data))
    return TournamentEvent(event, pairing=pairing_event_from_json(data))


# ----- protobuf -----


def tournament_status_from_pb(m: Any) -> str:
    """The status of a message with ``status_enum`` beside the deprecated ``status`` word
    (``Tournament``, ``CreateTournamentResponse``, ``CompeteTournamentEnded``): the enum,
    or the word where the enum is unset (a server older than the enum)."""
    return TOURNAMENT_STATUS_NAMES.get(m.status_enum) or m.status


def _opt(msg: Any, name: str) -> Optional[Any]:
    return getattr(msg, name) if msg.HasField(name) else None


def _json(text: str) -> Any:
    return json.loads(text) if text else {}


def cell_from_pb(c: Any) -> Cell:
    return Cell(c.x, c.y)


def observation_from_pb(o: Any) -> Observation:
    inv, dfd, ter = o.invader, o.defender, o.territory
    return Observation(
        ROLE_NAMES.get(o.role, "unspecified"),
        o.episode,
        o.step,
        Cell(inv.x, inv.y),
        Cell(dfd.x, dfd.y),
        Cell(ter.x, ter.y),
        o.state_id,
        tuple([ACTION_NAMES.get(a, "unspecified") for a in o.legal_actions]),
        o.done,
    )


def step_from_pb(s: Any) -> StepResult:
    done = s.done
    actions = s.actions
    if done and s.HasField("outcome"):
        oc = s.outcome
        outcome: Optional[Outcome] = Outcome(OUTCOME_NAMES.get(oc.kind, "unspecified"), oc.distance)
    else:
        outcome = None
    timeouts = s.timeouts
    return StepResult(
        observation_from_pb(s.observation),
        s.reward + 0.0,
        done,
        outcome,
        JointActions(
            ACTION_NAMES.get(actions.invader, "unspecified"),
            ACTION_NAMES.get(actions.defender, "unspecified"),
        ),
        tuple([ROLE_NAMES.get(r, "unspecified") for r in timeouts]) if timeouts else (),
        MATCH_STATUS_NAMES.get(s.match_status, "unspecified"),
    )


def created_from_pb(c: Any) -> CreatedMatch:
    return CreatedMatch(
        id=c.id,
        tokens={_name(ROLE_NAMES, s.role): s.token for s in c.seats},
        observation=observation_from_pb(c.observation),
        observations={_name(ROLE_NAMES, o.role): observation_from_pb(o) for o in c.observations},
    )


def match_from_pb(m: Any) -> Match:
    seats = {}
    for s in m.seats:
        role = _name(ROLE_NAMES, s.role)
        seats[role] = SeatInfo(
            role=role,
            kind=_name(SEAT_KIND_NAMES, s.kind),
            policy=_opt(s, "policy"),
            policy_id=_opt(s, "policy_id"),
            timeouts=s.timeouts,
            consecutive_timeouts=s.consecutive_timeouts,
            forfeited=s.forfeited,
        )
    sc = m.score
    forfeited_by = _opt(m, "forfeited_by")
    return Match(
        id=m.id,
        status=_name(MATCH_STATUS_NAMES, m.status),
        game_name=m.game_name,
        game=_json(m.game_json),
        seats=seats,
        seed=m.seed,
        move_deadline_ms=m.move_deadline_ms,
        episode=m.episode,
        step=m.step,
        invader=cell_from_pb(m.invader),
        defender=cell_from_pb(m.defender),
        done=m.done,
        score=Score(
            episodes=sc.episodes,
            captures=sc.captures,
            invasions=sc.invasions,
            truncations=sc.truncations,
            abandoned=sc.abandoned,
            total_distance=sc.total_distance,
            mean_distance=_opt(sc, "mean_distance"),
        ),
        forfeited_by=None if forfeited_by is None else _name(ROLE_NAMES, forfeited_by),
        created_at_ms=m.created_at_ms,
        updated_at_ms=m.updated_at_ms,
        reproducible=m.reproducible,
        draw_secret=_opt(m, "draw_secret"),
    )


def replay_from_pb(r: Any) -> Replay:
    return Replay(
        id=r.id,
        game=_json(r.game_json),
        episodes=tuple(
            Episode(
                number=e.number,
                invader_start=cell_from_pb(e.invader_start),
                defender_start=cell_from_pb(e.defender_start),
                moves=tuple(
                    Move(
                        _name(ACTION_NAMES, mv.invader),
                        _name(ACTION_NAMES, mv.defender),
                        tuple(_name(ROLE_NAMES, t) for t in mv.timeouts),
                    )
                    for mv in e.moves
                ),
                outcome=OUTCOME_NAMES.get(e.outcome),
                distance=_opt(e, "distance"),
            )
            for e in r.episodes
        ),
    )


def policy_from_pb(p: Any) -> Policy:
    return Policy(
        id=p.id,
        name=p.name,
        game=p.game,
        role=_name(ROLE_NAMES, p.role),
        algorithm=p.algorithm,
        reference=p.reference,
        exploitability=_opt(p, "exploitability"),
        hash=p.hash,
        iterations=p.iterations,
        seed=p.seed,
        parameters=_json(p.params_json),
        created_at_ms=p.created_at_ms,
    )


def preset_from_pb(p: Any) -> Preset:
    return Preset(name=p.name, game=_json(p.game_json))


def _start_policy(msg: Any, name: str) -> Optional[dict[str, float]]:
    if not msg.HasField(name):
        return None
    return {_name(ACTION_NAMES, a.action): a.probability for a in getattr(msg, name).actions}


def solution_from_pb(s: Any) -> Solution:
    return Solution(
        game_name=s.game_name,
        game=_json(s.game_json),
        value=s.value,
        invader_value=s.invader_value,
        defender_policy=_start_policy(s, "defender_policy"),
        invader_policy=_start_policy(s, "invader_policy"),
        states=s.states,
        sweeps=s.sweeps,
        tolerance=s.tolerance,
    )


def training_from_pb(t: Any, owner_token: Optional[str] = None) -> Training:
    """A ``Training`` message; ``owner_token`` is the one ``StartTrainingResponse``
    carries beside it (an empty one reads None)."""
    return Training(
        id=t.id,
        status=_name(TRAINING_STATUS_NAMES, t.status),
        game=t.game,
        defender=Learner(t.defender.algorithm, _json(t.defender.params_json)),
        invader=Learner(t.invader.algorithm, _json(t.invader.params_json)),
        iterations=t.iterations,
        seed=t.seed,
        done=t.done,
        curve=tuple(
            CurvePoint(
                iteration=c.iteration,
                mean_distance=c.mean_distance,
                capture_rate=c.capture_rate,
                invasion_rate=c.invasion_rate,
                truncation_rate=c.truncation_rate,
                defender_start=tuple(c.defender_start),
                invader_start=tuple(c.invader_start),
            )
            for c in t.curve
        ),
        defender_policy=_opt(t, "defender_policy"),
        invader_policy=_opt(t, "invader_policy"),
        error=_opt(t, "error"),
        created_at_ms=t.created_at_ms,
        updated_at_ms=t.updated_at_ms,
        owner_token=owner_token or None,
    )


# ----- tournaments (protobuf) -----


def _standing_from_pb(s: Any) -> Standing:
    ci = (s.ci95_low, s.ci95_high) if s.HasField("ci95_low") and s.HasField("ci95_high") else None
    return Standing(
        name=s.name,
        episodes=s.episodes,
        mean_distance=_opt(s, "mean_distance"),
        ci95=ci,
        capture_rate=_opt(s, "capture_rate"),
        invasion_rate=_opt(s, "invasion_rate"),
        truncation_rate=_opt(s, "truncation_rate"),
        timeouts=s.timeouts,
        forfeits=s.forfeits,
        rating=_opt(s, "rating"),
        rating_se=_opt(s, "rating_se"),
        exploitability=_opt(s, "exploitability"),
    )


def tournament_from_pb(t: Any) -> Tournament:
    return Tournament(
        id=t.id,
        status=tournament_status_from_pb(t),
        game_name=t.game_name,
        game=_json(t.game_json),
        episodes=t.episodes,
        seed=t.seed,
        move_deadline_ms=t.move_deadline_ms,
        grace_ms=t.grace_ms,
        progress=Progress(t.done, t.total, t.failed),
        nash_distance=_opt(t, "nash_distance"),
        entrants=tuple(
            Entrant(
                name=e.name,
                kind=e.kind,
                defender_policy=_opt(e, "defender_policy"),
                invader_policy=_opt(e, "invader_policy"),
                learner=None,  # not in EntrantInfo
                connected=_opt(e, "connected"),
                defender_exploitability=_opt(e, "defender_exploitability"),
                invader_exploitability=_opt(e, "invader_exploitability"),
            )
            for e in t.entrants
        ),
        standings=Standings(
            defender=tuple(_standing_from_pb(s) for s in t.defender_standings),
            invader=tuple(_standing_from_pb(s) for s in t.invader_standings),
        ),
        pairwise=Pairwise(
            entrants=tuple(row.defender for row in t.pairwise),
            mean_distance=tuple(
                tuple(_opt(c, "value") for c in row.mean_distance) for row in t.pairwise
            ),
        ),
        error=_opt(t, "error"),
        created_at_ms=t.created_at_ms,
        updated_at_ms=t.updated_at_ms,
    )


def created_tournament_from_pb(c: Any) -> CreatedTournament:
    return CreatedTournament(
        id=c.id,
        status=tournament_status_from_pb(c),
        entrants=tuple(CreatedEntrant(e.name, e.kind, _opt(e, "token")) for e in c.entrants),
        owner_token=c.owner_token or None,
    )


def pairing_event_from_pb(p: Any) -> PairingEvent:
    return PairingEvent(
        tournament_id=p.tournament_id,
        pairing=p.pairing,
        defender=p.defender,
        invader=p.invader,
        match_id=_opt(p, "match_id"),
        episodes=p.episodes,
        mean_distance=_opt(p, "mean_distance"),
        forfeited_by=ROLE_NAMES.get(p.forfeited_by),
        error=_opt(p, "error"),
    )


def tournament_event_from_pb(w: Any) -> TournamentEvent:
    kind = w.WhichOneof("event")
    if kind == "tournament":
        return TournamentEvent(kind, tournament=tournament_from_pb(w.tournament))
    if kind is None:
        return TournamentEvent("unspecified")
    return TournamentEvent(kind, pairing=pairing_event_from_pb(getattr(w, kind)))


def assignment_from_pb(tournament_id: str, m: Any) -> Assignment:
    """The assignment of a ``CompeteMatchStarted`` (the stream plays the seat: no token)."""
    return Assignment(
        tournament_id=tournament_id,
        match_id=m.match_id,
        token=None,
        role=_name(ROLE_NAMES, m.role),
        opponent=m.opponent,
        episodes=m.episodes,
        move_deadline_ms=m.move_deadline_ms,
        pairing=m.pairing,
    )


# ----- batches -----

RECORD_NAMES = {1: "full", 2: "summary", 3: "none"}
RECORD_VALUES = {v: k for k, v in RECORD_NAMES.items()}
_ENTRY_CODES = {w: k for k, w in enumerate(BATCH_ENTRIES)}
_OUTCOME_CODES = {w: k for k, w in enumerate(BATCH_OUTCOMES) if w}


def _codes(words: Any, table: dict[str, int]) -> np.ndarray:
    return np.fromiter((table.get(w, 0) if w else 0 for w in words), np.int64, len(words))


def batch_from_json(b: dict[str, Any]) -> Batch:
    return Batch(
        id=b["id"],
        role=b["role"],
        game_name=b["game_name"],
        game=b["game"],
        match_ids=tuple(b["match_ids"]),
        opponents=tuple(b["opponents"]),
        record=b.get("record") or "summary",
        seed=b["seed"],
        actions=tuple(b["actions"]),
        opponent_actions=tuple(b["opponent_actions"]),
        open_matches=b["open_matches"],
        steps=b["steps"],
        created_at_ms=b["created_at_ms"],
        reproducible=bool(b.get("reproducible", False)),
    )


def batch_observations_from_json(o: dict[str, Any]) -> BatchObservations:
    """The REST columns (``invader`` and ``defender`` are left out: they follow from
    ``state_id``)."""
    return check_batch_observations(
        BatchObservations(
            entry=_codes(o["entry"], _ENTRY_CODES),
            state_id=np.array(o["state_id"], dtype=np.int64),
            episode=np.array(o["episode"], dtype=np.int64),
            step=np.array(o["step"], dtype=np.int64),
            reward=np.array(o["reward"], dtype=np.float64),
            terminated=np.array(o["terminated"], dtype=bool),
            truncated=np.array(o["truncated"], dtype=bool),
            outcome=_codes(o["outcome"], _OUTCOME_CODES),
            distance=np.array(o["distance"], dtype=np.int64),
            opponent_action=np.array(o["opponent_action"], dtype=np.int64),
            errors=tuple(
                BatchMatchError(e["index"], e["code"], e["message"]) for e in o.get("errors") or ()
            ),
        ),
        "rest",
    )


def created_batch_from_json(c: dict[str, Any]) -> CreatedBatch:
    return CreatedBatch(
        batch=batch_from_json(c["batch"]),
        token=c["token"],
        observations=batch_observations_from_json(c["observations"]),
    )


def batch_from_pb(b: Any) -> Batch:
    return Batch(
        id=b.id,
        role=_name(ROLE_NAMES, b.role),
        game_name=b.game_name,
        game=_json(b.game_json),
        match_ids=tuple(b.match_ids),
        opponents=tuple(b.opponents),
        record=RECORD_NAMES.get(b.record, "summary"),
        seed=b.seed,
        actions=tuple([_name(ACTION_NAMES, a) for a in b.actions]),
        opponent_actions=tuple([_name(ACTION_NAMES, a) for a in b.opponent_actions]),
        open_matches=b.open_matches,
        steps=b.steps,
        created_at_ms=b.created_at_ms,
        reproducible=b.reproducible,
    )


def _column(values: Any, dtype: Any) -> np.ndarray:
    return np.fromiter(values, dtype, len(values))


def batch_observations_from_pb(o: Any) -> BatchObservations:
    return check_batch_observations(
        BatchObservations(
            entry=_column(o.entry, np.int64),
            state_id=_column(o.state_id, np.int64),
            episode=_column(o.episode, np.int64),
            step=_column(o.step, np.int64),
            reward=_column(o.reward, np.float64),
            terminated=_column(o.terminated, bool),
            truncated=_column(o.truncated, bool),
            outcome=_column(o.outcome, np.int64),
            distance=_column(o.distance, np.int64),
            opponent_action=_column(o.opponent_action, np.int64),
            errors=tuple(BatchMatchError(e.index, e.code, e.message) for e in o.errors),
        ),
        "stream",
    )


def check_batch_observations(o: BatchObservations, transport: str) -> BatchObservations:
    """The reply, once its columns are seen to have one length."""
    n = len(o.entry)
    for name in BatchObservations.__slots__:
        if name != "errors" and len(getattr(o, name)) != n:
            raise TerritoryError(
                "protocol_error",
                f"a batch reply's columns differ in length: {n} entries, "
                f"{len(getattr(o, name))} of {name}",
                transport=transport,
            )
    return o


def batch_actions(actions: Any) -> np.ndarray:
    """A step's actions as a 1-D int64 array of action indices (one per match, in column
    order). Integers only; a negative one is refused as ``illegal_action`` here (no
    transport carries it); the count and the upper bound are the server's to check."""
    a = np.asarray(actions)
    if a.ndim != 1:
        if a.ndim == 0:
            raise TypeError(
                f"a batch step takes one action index per match (a sequence), got {actions!r}"
            )
        raise ValueError(
            f"a batch step takes a 1-D sequence of action indices, got shape {a.shape}"
        )
    if a.dtype.kind not in "iu":
        whole = a.dtype.kind == "f" and bool(np.all(np.isfinite(a)) and np.all(a == np.round(a)))
        if a.size == 0 or whole:
            a = a.astype(np.int64)
        else:
            raise TypeError(
                f"batch actions are integer action indices, got {a.dtype} values {actions!r}"
            )
    a = a.astype(np.int64, copy=False)
    if a.size and (a.min() < 0 or a.max() > 0xFFFFFFFF):
        bad = int(np.flatnonzero((a < 0) | (a > 0xFFFFFFFF))[0])
        raise TerritoryError(
            "illegal_action",
            f"action {int(a[bad])} of match {bad} is not an action index (0 or more); "
            "nothing moved",
            grpc_status="INVALID_ARGUMENT",
        )
    return a


# ----- request arguments -----


def parse_learner(text: str) -> Learner:
    """``"ALGO"`` or ``"ALGO:key=value,..."``, read as the server reads it: each value as
    JSON (a number, a boolean) when it parses, else as a string."""
    name, _, rest = text.partition(":")
    params: dict[str, Any] = {}
    for pair in filter(None, rest.split(",")):
        key, sep, value = pair.partition("=")
        if not sep:
            raise ValueError(f"{text!r}: expected key=value, got {pair!r}")
        try:
            params[key.strip()] = json.loads(value)
        except ValueError:
            params[key.strip()] = value
    return Learner(name, params)


def learner_arg(v: Any) -> Learner:
    """A learner argument: ``"minimax-q"``, ``"wolf-phc:exploration=0.05"``, a
    :class:`Learner`, or ``{"algorithm", "params"}``."""
    if isinstance(v, Learner):
        return v
    if isinstance(v, str):
        return parse_learner(v)
    if isinstance(v, dict) and "algorithm" in v:
        return Learner(v["algorithm"], dict(v.get("params") or {}))
    raise TypeError(f"a learner is an algorithm name, a Learner or a dict, got {v!r}")


#: The kinds of an entrant (exactly one per entrant; ``defender`` goes with ``invader``).
ENTRANT_KINDS = ("policy", "defender", "invader", "learner", "remote")
_LEARNER_KEYS = ("algorithm", "params", "iterations", "opponent")


def _learner_entrant(v: Any) -> Any:
    if isinstance(v, Learner):
        return {"algorithm": v.algorithm, "params": dict(v.params)}
    if isinstance(v, str):
        learner = parse_learner(v)
        if not learner.params:
            return {"algorithm": learner.algorithm}
        return {"algorithm": learner.algorithm, "params": dict(learner.params)}
    if isinstance(v, Mapping):
        return dict(v)
    return v  # left for the server to refuse


def entrant_specs(entrants: Any) -> list[dict[str, Any]]:
    """Entrant arguments as the REST API's entrant objects.

    ``entrants`` is a sequence of dicts in that shape (``{"name": "mq", "policy":
    "minimax-q"}``, ``{"name": "x", "defender": ..., "invader": ...}``, ``{"name": "w",
    "learner": {"algorithm": "wolf-phc", "iterations": 20000}}``, ``{"name": "me",
    "remote": True}``), or a mapping name -> kind: ``"remote"``, a policy label or name,
    a :class:`Learner`, or a dict of the kind's keys.
    """
    if isinstance(entrants, Mapping):
        out = []
        for name, v in entrants.items():
            if v == "remote":
                out.append({"name": name, "remote": True})
            elif isinstance(v, str):
                out.append({"name": name, "policy": v})
            elif isinstance(v, Learner):
                out.append({"name": name, "learner": _learner_entrant(v)})
            elif isinstance(v, Mapping):
                out.append({"name": name, **v})
            else:
                raise TypeError(
                    f"entrant {name!r}: 'remote', a policy, a Learner or a dict, got {v!r}"
                )
    elif isinstance(entrants, (str, bytes)):
        raise TypeError("entrants is a list of entrant dicts or a mapping name -> kind")
    else:
        out = [dict(e) for e in entrants]
    for e in out:
        if "learner" in e:
            e["learner"] = _learner_entrant(e["learner"])
    return out
