"""PlantSampleBatch CDR: the packer and reader here against rosbags' serializer.

rosbags serializes from the message definition in msg_defs (independent of the struct
layout written by hand in psmeid_ros.bag.cdr): its bytes must decode here to the same
values, our bytes must deserialize in rosbags to the same values, for batch sizes that
exercise every padding case; and the logger's one-by-one copies must be the PlantSample
bytes the per-sample path packs.
"""

from __future__ import annotations

import numpy as np
import pytest

from psmeid_ros.bag.cdr import (
    BATCH_FLOATS,
    pack_plant_batch,
    pack_plant_batch_decoded,
    pack_plant_sample,
    unbatch_plant_messages,
    unbatch_plant_samples,
    unpack_plant_batch,
)
from psmeid_ros.bag.types import suite_typestore

TS = suite_typestore()
PSB = "psmeid_msgs/msg/PlantSampleBatch"


def _values(n: int):
    rng = np.random.default_rng(n)
    outs = rng.standard_normal((n, 7))
    err = rng.random(n)
    rel = rng.random(n) > 0.5
    states = rng.integers(0, 4, n).astype(np.uint8)
    return outs, err, rel, states


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7, 10, 100, 101])
def test_packed_batch_round_trips_through_rosbags(n):
    outs, err, rel, states = _values(n)
    stamp, first, period = 3 * 10**9 + 70_000, 300_007, 10_000
    ours = pack_plant_batch(stamp, first, period, outs, err, rel, states)
    msg = TS.deserialize_cdr(ours, PSB)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (3, 70_000)
    assert (msg.first_sample_index, msg.sample_period_ns, msg.count) == (first, period, n)
    for i, name in enumerate(BATCH_FLOATS[:7]):
        assert np.array_equal(getattr(msg, name), outs[:, i]), name
    assert np.array_equal(msg.local_error, err)
    assert np.array_equal(np.asarray(msg.switch_released, dtype=bool), rel)
    assert np.array_equal(np.asarray(msg.plant_state, dtype=np.uint8), states)
    # rosbags' own bytes decode here to the same values
    theirs = TS.serialize_cdr(msg, PSB)
    assert len(theirs) == len(ours)
    for data in (ours, bytes(theirs)):
        b = unpack_plant_batch(data)
        assert (b.stamp_ns, b.first_sample_index, b.sample_period_ns, b.count) == (
            stamp,
            first,
            period,
            n,
        )
        assert np.array_equal(b.floats[:7].T, outs) and np.array_equal(b.floats[7], err)
        assert np.array_equal(b.switch_released, rel)
        assert np.array_equal(b.plant_state, states)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 25, 28, 101])
def test_the_packed_and_decoded_batch_is_what_the_reader_decodes(n):
    """What the plant hands the readers on the bus with the bytes is what unpacking the
    bytes gives, field by field (and the bytes are pack_plant_batch's)."""
    outs, err, rel, states = _values(n)
    stamp, first, period = 3 * 10**9 + 70_000, 300_007, 10_000
    data, got = pack_plant_batch_decoded(stamp, first, period, outs, err, rel, states)
    assert data == pack_plant_batch(stamp, first, period, outs, err, rel, states)
    want = unpack_plant_batch(data)
    assert (got.stamp_ns, got.first_sample_index, got.sample_period_ns, got.count) == (
        want.stamp_ns,
        want.first_sample_index,
        want.sample_period_ns,
        want.count,
    )
    assert got.floats.shape == want.floats.shape == (8, n)
    assert np.array_equal(got.floats, want.floats)
    assert got.switch_released.dtype == want.switch_released.dtype
    assert np.array_equal(got.switch_released, want.switch_released)
    assert got.plant_state.dtype == want.plant_state.dtype
    assert np.array_equal(got.plant_state, want.plant_state)


@pytest.mark.parametrize("n", [1, 3, 10])
def test_unbatched_copies_are_the_per_sample_messages(n):
    # twice per size: the second batch reuses the first one's record template
    for shift in (0, 1):
        outs, err, rel, states = _values(n)
        outs, err, rel = outs + shift, err * (1 + shift), rel ^ bool(shift)
        first = 5 + 1000 * shift
        data = pack_plant_batch(50_000 + shift, first, 10_000, outs, err, rel, states)
        msgs, stamps = unbatch_plant_samples(data)
        assert stamps == [50_000 + shift + 10_000 * i for i in range(n)]
        for i in range(n):
            want = pack_plant_sample(
                stamps[i], first + i, *outs[i].tolist(), bool(rel[i]), float(err[i]),
                int(states[i]),
            )  # fmt: skip
            assert msgs[i] == want


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7, 10, 25])
def test_batches_unbatched_at_once_are_the_per_sample_messages(n):
    """A poll's batches copied out at once: every sample's PlantSample bytes (as the
    per-sample path packs them) and stamp, in order, and each batch's last index and
    state; batches of another size or of rosbags' own bytes with a frame_id are left to
    the batch-by-batch path (None)."""
    batches, want, want_stamps, want_ends = [], [], [], []
    for j in range(4):  # stamps not a multiple of the period, sizes 1 .. 25
        outs, err, rel, states = _values(n + 10 * j)
        outs, err, rel, states = outs[:n], err[:n], rel[:n], states[:n]
        stamp, first, period = 7 + 10**9 * j + 30_000 * j, 40 * j + 3, 10_000 + j
        batches.append(pack_plant_batch(stamp, first, period, outs, err, rel, states))
        for i in range(n):
            want.append(
                pack_plant_sample(
                    stamp + period * i, first + i, *outs[i].tolist(), bool(rel[i]),
                    float(err[i]), int(states[i]),
                )
            )  # fmt: skip
            want_stamps.append(stamp + period * i)
        want_ends.append((first + n - 1, int(states[-1])))
    got = unbatch_plant_messages(batches)
    assert got is not None
    msgs, stamps, ends = got
    assert msgs == want and stamps == want_stamps and ends == want_ends
    # the same as the batch-by-batch copies
    assert msgs == [m for b in batches for m in unbatch_plant_samples(b)[0]]
    outs, err, rel, states = _values(n + 1)
    other = pack_plant_batch(0, 0, 10_000, outs, err, rel, states)
    assert unbatch_plant_messages([*batches, other]) is None
    msg = TS.deserialize_cdr(batches[0], PSB)
    msg.header.frame_id = "hull"
    assert unbatch_plant_messages([bytes(TS.serialize_cdr(msg, PSB))]) is None
    assert unbatch_plant_messages([]) is None
