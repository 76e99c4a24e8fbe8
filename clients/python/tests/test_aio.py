"""The asyncio clients (territory_client.aio) against the real server, over both
transports: the blocking clients' results for the same calls, the errors by code, the
Play stream, trainings, tournaments played by compete() with plain and async agents,
many seats in one event loop."""

from __future__ import annotations

import asyncio
import dataclasses

import pytest

from territory_client import GrpcClient, RestClient, TerritoryError, aio
from territory_client.policy import policy_document

TRANSPORTS = ["rest", "grpc"]


def run(coro):
    return asyncio.run(coro)


def aio_client(server, transport: str):
    if transport == "rest":
        return aio.RestClient(server.http_url, timeout=30)
    return aio.GrpcClient(server.grpc_target, timeout=30)


def sync_client(server, transport: str):
    if transport == "rest":
        return RestClient(server.http_url, timeout=30)
    return GrpcClient(server.grpc_target, timeout=30)


PLAN = ["right", "down", "right", "down", "right", "down", "right", "down"]


def play_plan(client, match_id: str, token: str) -> None:
    for action in PLAN:
        if client.step(match_id, token, action).done:
            client.reset(match_id, token)


async def aplay_plan(client, match_id: str, token: str) -> None:
    for action in PLAN:
        if (await client.step(match_id, token, action)).done:
            await client.reset(match_id, token)


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_the_same_results_as_the_blocking_client(server, transport):
    """A seeded match played the same way gives the same match and replay."""
    with sync_client(server, transport) as s:
        m = s.create_match("paper-6x6", defender="minimax-q", seed=11, reproducible=True)
        play_plan(s, m.id, m.tokens["invader"])
        want_match, want_replay = s.get_match(m.id), s.replay(m.id)
        presets, solution = s.list_presets(), s.solution("paper-6x6")
        policies = s.list_policies()

    async def main():
        async with aio_client(server, transport) as c:
            assert c.transport == transport
            created = await c.create_match(
                "paper-6x6", defender="minimax-q", seed=11, reproducible=True
            )
            assert (await c.get_match(created.id)).reproducible
            assert created.observation == m.observation
            await aplay_plan(c, created.id, created.tokens["invader"])
            got_match, got_replay = await c.get_match(created.id), await c.replay(created.id)
            assert created.id in [x.id for x in await c.list_matches(limit=1000)]
            closed = await c.close_match(created.id, created.tokens["invader"])
            assert closed.status == "closed"
            assert await c.list_presets() == presets
            assert await c.get_preset(presets[0].name) == presets[0]
            assert (await c.solution("paper-6x6")) == solution
            six = presets[[p.name for p in presets].index("paper-6x6")].game
            assert (await c.solution(game=six)).value == pytest.approx(2 * 0.9**5)
            listed = await c.list_policies()
            assert [p.id for p in policies] == [p.id for p in listed[: len(policies)]]
            return got_match, got_replay

    got_match, got_replay = run(main())
    ignore = dict(id="", created_at_ms=0, updated_at_ms=0)
    assert dataclasses.replace(got_match, **ignore) == dataclasses.replace(want_match, **ignore)
    assert got_replay.episodes == want_replay.episodes


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_errors_by_code(server, transport):
    async def main():
        async with aio_client(server, transport) as c:
            m = await c.create_match("paper-6x6", defender="nash", seed=1)
            token = m.tokens["invader"]
            with pytest.raises(TerritoryError) as e:
                await c.step(m.id, "not-the-token", "up")
            assert e.value.code == "invalid_token" and e.value.status == 401
            with pytest.raises(TerritoryError) as e:
                await c.step(m.id, token, "stay")
            assert e.value.code in ("illegal_action", "unknown_action")
            with pytest.raises(TerritoryError) as e:
                await c.get_policy("no/such/policy")
            assert e.value.code == "policy_not_found" and e.value.status == 404
            with pytest.raises(TerritoryError) as e:
                await c.get_preset("paper-9x9")
            assert e.value.code == "unknown_preset"
            with pytest.raises(TerritoryError) as e:
                await c.list_matches(0)
            assert e.value.code == "invalid_request"
            await c.close_match(m.id, token)
            with pytest.raises(TerritoryError) as e:
                await c.step(m.id, token, "up")
            assert e.value.code == "match_over" and e.value.status == 409

    run(main())


def test_wrong_ports_and_addresses(server):
    async def main():
        async with aio.GrpcClient(server.http) as g:
            with pytest.raises(TerritoryError) as e:
                await g.list_presets()
            assert e.value.code == "wrong_port" and "REST port" in e.value.message
            with pytest.raises(TerritoryError) as e:
                await g.play("m_0000000000000000", "x")
            assert e.value.code == "wrong_port"
        async with aio.RestClient(server.grpc) as r:
            with pytest.raises(TerritoryError) as e:
                await r.list_presets()
            assert e.value.code == "wrong_port" and "gRPC port" in e.value.message
        async with aio.connect(server.http_url) as c:
            assert isinstance(c, aio.RestClient) and await c.list_presets()
        async with aio.connect(f"http://{server.grpc}", "grpc") as c:
            assert isinstance(c, aio.GrpcClient) and await c.list_presets()

    run(main())
    with pytest.raises(TerritoryError) as e:
        aio.GrpcClient("https://127.0.0.1:1")
    assert e.value.code == "invalid_address"


def test_play_stream_sessions(server):
    async def main():
        async with aio.GrpcClient(server.grpc_target, timeout=30) as c:
            m = await c.create_match("paper-6x6", defender="minimax-q", seed=7)
            session = await c.play(m.id, m.tokens["invader"])
            assert session.role == "invader" and session.observation == m.observation
            assert session.match.game["width"] == 6
            with pytest.raises(TerritoryError) as e:
                await session.act("stay")  # not an action of the 6x6 invader
            assert e.value.code in ("illegal_action", "unknown_action")
            result = await session.act("right")  # the stream goes on after a refusal
            assert result.observation.invader == (1, 0)
            while not result.done:
                result = await session.act("down")
            first = await session.reset()
            assert first.episode == 2 and first.step == 0
            await session.submit("right")
            assert (await session.receive()).observation.step == 1
            closed = await session.close()
            assert closed.status == "closed" and closed.score.episodes == 1
            with pytest.raises(TerritoryError) as e:
                await session.act("up")
            assert e.value.code == "match_over"

    run(main())


def test_many_seats_in_one_event_loop(server):
    """Sixteen agents, each a seat against a server policy, played at once by one loop;
    each match's score is what its own agent saw."""

    async def agent(c, seed):
        m = await c.create_match("paper-6x6", defender="random", seed=seed)
        session = await c.play(m.id, m.tokens["invader"])
        outcomes = []
        for _ in range(3):
            result = await session.act("right")
            while not result.done:
                result = await session.act("down" if result.observation.step % 2 else "right")
            outcomes.append(result.outcome.kind)
            if len(outcomes) < 3:
                await session.reset()
        closed = await session.close()
        return outcomes, closed

    async def main():
        async with aio.GrpcClient(server.grpc_target, timeout=60) as c:
            return await asyncio.gather(*(agent(c, seed) for seed in range(16)))

    for outcomes, closed in run(main()):
        assert closed.score.episodes == 3
        assert closed.score.captures == outcomes.count("capture")
        assert closed.score.invasions == outcomes.count("invasion")


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_trainings_and_policies(server, transport):
    async def main():
        async with aio_client(server, transport) as c:
            job = await c.start_training(
                defender="minimax-q", invader="q-learning", iterations=400, seed=3, eval_every=200
            )
            assert job.game == "paper-6x6"
            seen = [t async for t in c.watch_training(job.id)]
            assert seen and seen[-1].finished and seen[-1].done == 400
            final = await c.wait_training(job.id, timeout=60)
            assert final.status == "finished" and [p.iteration for p in final.curve] == [
                0,
                200,
                400,
            ]
            assert job.id in [t.id for t in await c.list_trainings()]
            assert (await c.get_training(job.id)).defender_policy == final.defender_policy
            trained = await c.get_policy(f"trainings/{job.id}/invader/q-learning")
            assert trained.policy.id == final.invader_policy
            game = (await c.get_preset("paper-6x6")).game
            doc = policy_document(game, "invader", probabilities={}, algorithm="uniform")
            up = await c.upload_policy(f"tests/aio/{transport}/{job.id}", doc)
            assert up.hash == doc["hash"]
            random_invader = {p.name: p for p in await c.list_policies()}[
                "paper-6x6/invader/random"
            ]
            # The uniform table is the reference random invader: the same exact value.
            assert up.exploitability == pytest.approx(random_invader.exploitability, abs=1e-9)
            assert up.hash == random_invader.hash

    run(main())


def greedy(obs):
    """Toward the territory (invader) or toward the invader (defender)."""
    me = obs.invader if obs.role == "invader" else obs.defender
    goal = obs.territory if obs.role == "invader" else obs.invader
    if goal.x > me.x and "right" in obs.legal_actions:
        return "right"
    if goal.x < me.x and "left" in obs.legal_actions:
        return "left"
    if goal.y > me.y and "down" in obs.legal_actions:
        return "down"
    return "up" if "up" in obs.legal_actions else obs.legal_actions[0]


async def async_greedy(obs):
    await asyncio.sleep(0)
    return greedy(obs)


def test_a_tournament_competed_over_both_transports(server):
    """Two remote entrants played at once by one event loop, one over gRPC (an async
    agent) and one over REST (a plain agent), watched over REST; three entrants make
    six pairings, four for each remote entrant, two episodes each."""

    async def main():
        async with (
            aio.GrpcClient(server.grpc_target, timeout=60) as g,
            aio.RestClient(server.http_url, timeout=60) as r,
        ):
            created = await g.create_tournament(
                "paper-6x6",
                entrants=[
                    {"name": "nash", "policy": "nash"},
                    {"name": "grpc", "remote": True},
                    {"name": "rest", "remote": True},
                ],
                episodes=2,
                seed=9,
                move_deadline_ms=10_000,
            )
            with pytest.raises(TerritoryError) as e:
                await g.next_match(created.id, created.tokens["grpc"])
            assert e.value.code == "not_supported"
            ended = []

            async def watch():
                return [ev async for ev in r.watch_tournament(created.id)]

            events, a, b = await asyncio.gather(
                watch(),
                g.compete(created.id, created.tokens["grpc"], async_greedy),
                r.compete(created.id, created.tokens["rest"], greedy, on_match_end=ended.append),
            )
            final = await r.get_tournament(created.id)
            assert [t.id for t in await g.list_tournaments()].count(created.id) == 1
            return events, a, b, ended, final

    events, a, b, ended, final = run(main())
    assert final.status == "finished" and final.progress.done == final.progress.total == 6
    for summary, name in ((a, "grpc"), (b, "rest")):
        assert summary.entrant == name and summary.status == "finished"
        assert len(summary.matches) == 4 and summary.episodes == 8
        assert all(m.status == "finished" and m.episodes == 2 for m in summary.matches)
    assert [m.assignment.match_id for m in ended] == [m.assignment.match_id for m in b.matches]
    assert events[-1].tournament.status == "finished"
    assert sum(ev.kind == "match_finished" for ev in events) >= 1
    for role in ("defender", "invader"):
        assert sorted(s.name for s in getattr(final.standings, role)) == ["grpc", "nash", "rest"]
        # Two pairings a role (one against each other entrant), two episodes each.
        assert all(s.episodes == 4 for s in getattr(final.standings, role))


async def _until(what, ready, timeout: float = 10.0):
    deadline = asyncio.get_running_loop().time() + timeout
    while True:
        value = await what()
        if ready(value):
            return value
        assert asyncio.get_running_loop().time() < deadline, f"still {value!r}"
        await asyncio.sleep(0.02)


def _refused(e, code: str, status: int, transport: str) -> None:
    assert (e.value.code, e.value.status, e.value.transport) == (code, status, transport)
    grpc_status = {401: "UNAUTHENTICATED", 403: "PERMISSION_DENIED", 409: "FAILED_PRECONDITION"}
    if transport == "rest":
        assert e.value.http_status == status
    else:
        assert e.value.grpc_status == grpc_status[status]


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_cancel_a_tournament(server, transport):
    async def main():
        async with aio_client(server, transport) as c, aio_client(server, transport) as stranger:
            created = await c.create_tournament(
                entrants={"nash": "nash", "away": "remote"}, episodes=1, grace_ms=60_000
            )
            other = await c.create_tournament(
                entrants={"nash": "nash", "away": "remote"}, episodes=1, grace_ms=60_000
            )
            assert created.owner_token and other.owner_token != created.owner_token
            # Another client instance has no owner token for it.
            with pytest.raises(TerritoryError) as e:
                await stranger.cancel_tournament(created.id)
            _refused(e, "missing_token", 401, transport)
            with pytest.raises(TerritoryError) as e:
                await stranger.cancel_tournament(created.id, owner_token=other.owner_token)
            _refused(e, "wrong_token", 403, transport)
            assert (await c.get_tournament(created.id)).status in ("pending", "running")
            # The creator's client sends the token it got.
            cancelled = await c.cancel_tournament(created.id)
            # Cancelling, or cancelled already where nothing was in flight.
            assert cancelled.status in ("cancelling", "cancelled")
            last = None
            async for ev in c.watch_tournament(created.id):
                last = ev
            assert last is not None and last.tournament.status == "cancelled"
            # Over: refused (in the instant between its final event and the end of its
            # run on the server, the cancel still answers it, cancelled: asked again).
            for _ in range(100):
                try:
                    again = await c.cancel_tournament(created.id)
                except TerritoryError:
                    break
                assert again.status == "cancelled"
                await asyncio.sleep(0.02)
            with pytest.raises(TerritoryError) as e:
                await c.cancel_tournament(created.id)
            _refused(e, "tournament_over", 409, transport)
            # Whoever holds the token may cancel.
            t = await stranger.cancel_tournament(other.id, owner_token=other.owner_token)
            assert t.status in ("cancelling", "cancelled")
            await _until(
                lambda: c.get_tournament(other.id), lambda t: t.status == "cancelled"
            )

    run(main())


@pytest.mark.parametrize("transport", TRANSPORTS)
def test_cancel_a_training(server, transport):
    async def main():
        async with aio_client(server, transport) as c, aio_client(server, transport) as stranger:
            job = await c.start_training(
                defender="q-learning", invader="q-learning", iterations=1_000_000_000, seed=3
            )
            try:
                assert job.owner_token and job.status in ("queued", "running")
                with pytest.raises(TerritoryError) as e:
                    await stranger.cancel_training(job.id)
                _refused(e, "missing_token", 401, transport)
                with pytest.raises(TerritoryError) as e:
                    await stranger.cancel_training(job.id, owner_token="0" * 32)
                _refused(e, "invalid_token", 401, transport)
                now = await _until(
                    lambda: c.get_training(job.id), lambda t: t.status != "queued", 120
                )
                assert now.status == "running"
                t = await c.cancel_training(job.id)
                # Cancelling (or cancelled, where the worker stopped before the reply).
                assert t.status in ("cancelling", "cancelled")
                assert t.finished == (t.status == "cancelled")
            except BaseException:
                await c.cancel_training(job.id)
                raise
            final = await c.wait_training(job.id, timeout=10)
            assert final.status == "cancelled" and final.defender_policy is None
            with pytest.raises(TerritoryError) as e:
                await c.get_policy(f"trainings/{job.id}/defender/q-learning")
            assert e.value.code == "policy_not_found"

    run(main())
