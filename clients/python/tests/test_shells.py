"""The blocking and the asyncio clients offer the same operations, and the asyncio
clients' batches (REST's batch calls, the batch sessions over REST and the gRPC
``PlayBatch`` stream, a REST batch joined on the stream) against the real server."""

from __future__ import annotations

import asyncio
import inspect

import numpy as np
import pytest

from territory_client import (
    BatchSession,
    GrpcClient,
    RestBatchSession,
    RestClient,
    TerritoryError,
    aio,
)

PAIRS = [
    (RestClient, aio.RestClient),
    (GrpcClient, aio.GrpcClient),
    (RestBatchSession, aio.RestBatchSession),
    (BatchSession, aio.BatchSession),
]

# Parameters only a blocking client has: the engine of its h2 streams (the asyncio
# client's streams run on grpc.aio).
BLOCKING_ONLY = {"engine"}


def public(cls) -> dict[str, object]:
    return {
        name: member
        for name, member in inspect.getmembers(cls)
        if not name.startswith("_") and inspect.isfunction(member)
    }


@pytest.mark.parametrize("blocking, asyncio_", PAIRS, ids=lambda c: c.__qualname__)
def test_both_shells_offer_the_same_operations(blocking, asyncio_):
    """Every public method of a blocking class is on its asyncio twin and the other way
    round, with the same parameters (a future operation cannot be added to one only)."""
    ours, theirs = public(blocking), public(asyncio_)
    # act_raw: the blocking Play stream's reply without the StepResult (the h2 engine's).
    assert set(ours) - {"act_raw"} == set(theirs)
    for name, member in ours.items():
        if name not in theirs:
            continue
        want = [p for p in inspect.signature(member).parameters if p not in BLOCKING_ONLY]
        got = [p for p in inspect.signature(theirs[name]).parameters if p not in BLOCKING_ONLY]
        assert got == want, name


def test_the_rest_operations_are_the_grpc_ones_and_the_batch_calls():
    """Over either transport the same operations, and REST's batch endpoints besides."""
    rest, grpc = set(public(RestClient)), set(public(GrpcClient))
    assert rest - grpc == {"create_batch", "step_batch", "reset_batch"}
    assert grpc - rest == {"play", "join_batch"}


def run(coro):
    return asyncio.run(coro)


def test_async_rest_batch_calls(server):
    """create_batch, step_batch, reset_batch, get_batch and close_batch, awaited, give
    what the blocking client gives for the same seeded batch."""
    actions = [[k % 4, (k + 1) % 4, 3] for k in range(12)]
    with RestClient(server.http_url, timeout=30) as s:
        created = s.create_batch(num_matches=3, seed=5, opponent="nash", reproducible=True)
        want = [s.step_batch(created.batch.id, created.token, a) for a in actions]
        want_reset = s.reset_batch(created.batch.id, created.token, seed=9)
        s.close_batch(created.batch.id, created.token)

    async def main():
        async with aio.RestClient(server.http_url, timeout=30) as c:
            b = await c.create_batch(num_matches=3, seed=5, opponent="nash", reproducible=True)
            assert (await c.get_batch(b.batch.id)).id == b.batch.id
            got = [await c.step_batch(b.batch.id, b.token, a) for a in actions]
            got_reset = await c.reset_batch(b.batch.id, b.token, seed=9)
            closed = await c.close_batch(b.batch.id, b.token)
            with pytest.raises(TerritoryError) as e:
                await c.get_batch(b.batch.id)
            return b, got, got_reset, closed, e.value

    b, got, got_reset, closed, missing = run(main())
    assert np.array_equal(b.observations.state_id, created.observations.state_id)
    for w, g in zip(want, got):
        assert np.array_equal(w.state_id, g.state_id)
        assert np.array_equal(w.reward, g.reward)
        assert np.array_equal(w.entry, g.entry)
    assert np.array_equal(want_reset.state_id, got_reset.state_id)
    assert closed.id == b.batch.id
    assert missing.code == "batch_not_found"


@pytest.mark.parametrize("transport", ["rest", "grpc"])
def test_async_batch_sessions(server, transport):
    """play_batch's session over either transport: step, reset with a seed, close; a
    refused step raises and the session goes on; the same replies as the blocking one."""
    if transport == "rest":
        blocking, client = RestClient(server.http_url, timeout=30), aio.RestClient(
            server.http_url, timeout=30
        )
    else:
        blocking = GrpcClient(server.grpc_target, timeout=30)
        client = aio.GrpcClient(server.grpc_target, timeout=30)
    actions = [np.array([k % 4, 3, (k * 7) % 4, 1]) for k in range(20)]
    with blocking:
        s = blocking.play_batch(num_matches=4, seed=21, opponent="nash", reproducible=True)
        want = [s.step(a) for a in actions]
        want_reset = s.reset(seed=4)
        s.close()

    async def main():
        async with client:
            session = await client.play_batch(
                num_matches=4, seed=21, opponent="nash", reproducible=True
            )
            assert session.is_open and session.batch_id == session.batch.id
            first = session.observations
            got = [await session.step(a) for a in actions]
            with pytest.raises(TerritoryError) as e:
                await session.step([0, 0])
            got_reset = await session.reset(seed=4)
            closed = await session.close()
            assert not session.is_open
            return first, got, e.value, got_reset, closed, session

    first, got, refused, got_reset, closed, session = run(main())
    assert first is not None and len(first.state_id) == 4
    for w, g in zip(want, got):
        assert np.array_equal(w.state_id, g.state_id)
        assert np.array_equal(w.reward, g.reward)
    assert refused.code == "batch_size_mismatch"
    assert np.array_equal(want_reset.state_id, got_reset.state_id)
    assert closed.id == session.batch.id


def test_async_join_batch_keeps_a_rest_batch_open(server):
    """aio.GrpcClient.join_batch plays a batch made over REST on the PlayBatch stream;
    leaving the stream leaves the batch open, and close_batch closes it."""

    async def main():
        async with aio.RestClient(server.http_url, timeout=30) as rest, aio.GrpcClient(
            server.grpc_target, timeout=30
        ) as grpc:
            created = await rest.create_batch(num_matches=2, seed=3)
            async with await grpc.join_batch(created.batch.id, created.token) as session:
                assert session.token == created.token
                step = await session.step([1, 2])
            assert not session.is_open
            still = await grpc.get_batch(created.batch.id)
            closed = await grpc.close_batch(created.batch.id, created.token)
            return created, step, still, closed

    created, step, still, closed = run(main())
    assert len(step.state_id) == 2
    assert still.id == created.batch.id
    assert closed.id == created.batch.id
