"""Arguments of the wrong type, refused at the call with ``invalid_argument`` (an
``ArgumentError``, also a ``TypeError``) naming the parameter and the shape it takes,
before anything is sent: no match is created, no move is played. A match step's action
that is not a str is the server's ``unknown_action`` instead (tests/test_errors.py)."""

from __future__ import annotations

import asyncio

import pytest

from territory_client import ArgumentError, TerritoryError, aio


def test_a_seat_given_as_a_dict_names_the_seat_and_its_shape(client):
    before = len(client.list_matches(limit=1000))
    with pytest.raises(ArgumentError) as e:
        client.create_match("paper-6x6", invader="remote", defender={"policy": "minimax-q"})
    assert e.value.code == "invalid_argument"
    assert isinstance(e.value, TypeError) and isinstance(e.value, TerritoryError)
    assert e.value.message.startswith('create_match: defender is a str: "remote" ')
    assert "\"minimax-q\"; got a dict ({'policy': 'minimax-q'})" in e.value.message
    with pytest.raises(ArgumentError, match=r"create_match: invader is a str: .*got a int \(7\)"):
        client.create_match("paper-6x6", invader=7, defender="minimax-q")
    assert len(client.list_matches(limit=1000)) == before  # nothing was sent


def test_a_step_with_a_missing_or_odd_argument_says_which(client):
    m = client.create_match("paper-6x6", invader="remote", defender="minimax-q", seed=1)
    token = m.tokens["invader"]
    with pytest.raises(TerritoryError, match=r"^unknown_action: unknown action None: an action is one of up, down"):
        client.step(m.id, token, None)
    with pytest.raises(ArgumentError, match=r"^invalid_argument: step\(match_id, token, action\): token is missing \(None\): it is a str: the seat's token"):
        client.step(m.id, None, "right")
    with pytest.raises(TerritoryError, match=r"^unknown_action: unknown action \{'action': 'right'\}: "):
        client.step(m.id, token, {"action": "right"})
    assert client.get_match(m.id).score.episodes == 0
    assert client.step(m.id, token, "right").observation.step == 1  # nothing had moved
    client.close_match(m.id, token)


def test_a_batch_opponent_given_as_a_dict_is_refused(client):
    with pytest.raises(ArgumentError, match=r"create_batch: opponent is a str: a server policy's id"):
        client.play_batch(num_matches=2, opponent={"policy": "random"})
    with pytest.raises(ArgumentError, match=r"create_batch: opponent\[1\] is a str"):
        client.play_batch(num_matches=2, opponent=["random", 3])


def test_the_play_stream_refuses_an_odd_action_and_goes_on(grpc_client):
    m = grpc_client.create_match("paper-6x6", invader="remote", defender="minimax-q", seed=1)
    session = grpc_client.play(m.id, m.tokens["invader"])
    with pytest.raises(TerritoryError, match=r"^unknown_action: unknown action \{'action': 'right'\}: "):
        session.act({"action": "right"})
    assert session.act("right").observation.step == 1
    session.close()


def test_the_asyncio_clients_check_too(server):
    async def main():
        for c in (aio.RestClient(server.http_url), aio.GrpcClient(server.grpc_target)):
            async with c:
                with pytest.raises(ArgumentError, match="create_match: defender is a str"):
                    await c.create_match("paper-6x6", defender={"policy": "minimax-q"})
                m = await c.create_match("paper-6x6", defender="minimax-q")
                with pytest.raises(TerritoryError, match="^unknown_action: unknown action None: "):
                    await c.step(m.id, m.tokens["invader"], None)
                await c.close_match(m.id, m.tokens["invader"])

    asyncio.run(main())
