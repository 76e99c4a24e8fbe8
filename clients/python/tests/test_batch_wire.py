"""The PlayBatch hot path's codec (no server): the bytes of a step written from an action
array, and replies decoded straight into NumPy, checked against protobuf's own."""

from __future__ import annotations

import numpy as np
import pytest

from territory_client import _batchwire as wire
from territory_client import _convert as cv
from territory_client import TerritoryError
from territory_client._pb import territory_pb2 as pb

COLUMNS = (
    "entry",
    "state_id",
    "episode",
    "step",
    "reward",
    "terminated",
    "truncated",
    "outcome",
    "distance",
    "opponent_action",
)


def observations(rng, n, big=False):
    top = 1 << 32 if big else 1296
    return pb.BatchObservations(
        entry=rng.integers(1, 4, n).tolist(),
        state_id=rng.integers(0, top, n).tolist(),
        episode=rng.integers(1, top, n).tolist(),
        step=rng.integers(0, 201, n).tolist(),
        reward=rng.choice([0.0, 10.0, -10.0, -3.0, 2.5], n).tolist(),
        terminated=rng.integers(0, 2, n).astype(bool).tolist(),
        truncated=rng.integers(0, 2, n).astype(bool).tolist(),
        outcome=rng.integers(0, 4, n).tolist(),
        distance=rng.integers(0, 11, n).tolist(),
        opponent_action=rng.integers(0, 4, n).tolist(),
    )


def assert_same(a, b):
    for name in COLUMNS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype, name
        np.testing.assert_array_equal(x, y, err_msg=name)
    assert a.errors == b.errors


@pytest.mark.parametrize("n", [1, 2, 64, 1024])
@pytest.mark.parametrize("big", [False, True])
def test_decoded_replies_are_protobufs(n, big):
    rng = np.random.default_rng(n)
    msg = observations(rng, n, big)
    for seq in (None, 0, 7, 1 << 40):
        resp = pb.PlayBatchResponse(observations=msg)
        if seq is not None:
            resp.seq = seq
        got = wire.decode_observations(resp.SerializeToString())
        assert got is not None
        assert got[0] == seq
        assert_same(got[1], cv.batch_observations_from_pb(msg))
        assert got[1].reward.flags.writeable


def test_other_replies_are_left_to_protobuf():
    opened = pb.PlayBatchResponse(opened=pb.PlayBatchResponse.Opened(token="t"))
    error = pb.PlayBatchResponse(error=pb.PlayError(status_code=3, code="illegal_action"))
    closed = pb.PlayBatchResponse(closed=pb.PlayBatchResponse.Closed())
    with_errors = pb.PlayBatchResponse(observations=observations(np.random.default_rng(1), 4))
    with_errors.observations.errors.add(index=2, code="match_over", message="closed")
    for resp in (opened, error, closed, with_errors):
        assert wire.decode_observations(resp.SerializeToString()) is None
    # Truncated or garbled bytes are not guessed at.
    data = pb.PlayBatchResponse(
        observations=observations(np.random.default_rng(2), 8)
    ).SerializeToString()
    for cut in (1, 5, len(data) // 2, len(data) - 1):
        assert wire.decode_observations(data[:cut]) is None
    assert wire.decode_observations(b"\xff" * 12) is None


def test_an_empty_reply():
    got = wire.decode_observations(
        pb.PlayBatchResponse(observations=pb.BatchObservations()).SerializeToString()
    )
    assert got is not None and len(got[1]) == 0


@pytest.mark.parametrize("actions", [[0], [1, 2, 3, 0], list(range(128)), [], [127] * 1024])
def test_encoded_steps_are_protobufs(actions):
    a = np.array(actions, dtype=np.int64)
    data = wire.encode_step(a)
    assert (
        data
        == pb.PlayBatchRequest(step=pb.PlayBatchRequest.Step(actions=actions)).SerializeToString()
    )
    assert list(pb.PlayBatchRequest.FromString(data).step.actions) == actions


def test_large_indices_go_through_protobuf():
    assert wire.encode_step(np.array([0, 128])) is None


def test_packed_varints():
    values = [0, 1, 127, 128, 300, 16383, 16384, (1 << 32) - 1, (1 << 63) - 1]
    data = pb.BatchObservations(episode=values[:-1]).SerializeToString()
    raw = np.frombuffer(data[2:], dtype=np.uint8)  # past the tag and the length
    np.testing.assert_array_equal(wire.packed_varints(raw), values[:-1])
    assert wire.packed_varints(np.array([0x80], dtype=np.uint8)) is None


def test_batch_actions_are_checked():
    np.testing.assert_array_equal(cv.batch_actions([1, 2]), [1, 2])
    np.testing.assert_array_equal(cv.batch_actions(np.array([1.0, 3.0])), [1, 3])
    assert cv.batch_actions([]).dtype == np.int64
    with pytest.raises(TypeError):
        cv.batch_actions(3)
    with pytest.raises(TypeError):
        cv.batch_actions([0.5])
    with pytest.raises(ValueError):
        cv.batch_actions([[1, 2]])
    with pytest.raises(TerritoryError) as e:
        cv.batch_actions([0, -1])
    assert e.value.code == "illegal_action" and "match 1" in e.value.message


@pytest.mark.parametrize("actions", [[0], [1, 2, 3, 0], list(range(128)), [127] * 1024, [3] * 200])
def test_the_hot_step_is_the_same_bytes(actions):
    a = np.array(actions, dtype=np.int64)
    for _ in range(2):  # the cached prefix too
        assert wire.encode_small_step(a) == wire.encode_step(a)


def test_the_hot_step_leaves_the_rest_to_the_checks():
    for a in ([0, -1], [0, 128], [[0, 1]], []):
        assert wire.encode_small_step(np.array(a, dtype=np.int64)) is None
