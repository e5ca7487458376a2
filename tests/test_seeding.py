"""Episode streams: reproducible, independent, validated."""

import numpy as np
import pytest

from graspfom.seeding import STREAM_NAMES, EpisodeStreams


def test_same_seed_same_draws_and_streams_differ():
    a, b = EpisodeStreams(7, 2), EpisodeStreams(7, 2)
    for name in STREAM_NAMES:
        np.testing.assert_array_equal(a.generator(name).random(4), b.generator(name).random(4))
    draws = [EpisodeStreams(7, 2).generator(n).random(4) for n in STREAM_NAMES]
    assert len({tuple(d) for d in draws}) == len(STREAM_NAMES)


def test_episodes_and_seeds_differ():
    assert not np.array_equal(EpisodeStreams(7, 0).layout.random(3), EpisodeStreams(7, 1).layout.random(3))
    assert not np.array_equal(EpisodeStreams(7, 0).layout.random(3), EpisodeStreams(8, 0).layout.random(3))


def test_int_seed_is_stable_and_bounded():
    s = EpisodeStreams(3).int_seed("policy")
    assert s == EpisodeStreams(3).int_seed("policy") and 0 <= s < 2**31


@pytest.mark.parametrize("bad", [-1, 1.5, "3", True])
def test_bad_seed_names_the_input(bad):
    with pytest.raises(ValueError, match="seed"):
        EpisodeStreams(bad)


def test_unknown_stream_lists_valid_ones():
    with pytest.raises(ValueError, match="layout"):
        EpisodeStreams(0).generator("noise")


def test_sub_generators_are_keyed_reproducible_and_apart_from_their_stream():
    s = EpisodeStreams(7, 2)
    a, b = s.sub_generator("occupancy", 0).random(4), s.sub_generator("occupancy", 1).random(4)
    np.testing.assert_array_equal(a, EpisodeStreams(7, 2).sub_generator("occupancy", 0).random(4))
    assert not np.array_equal(a, b)
    assert not np.array_equal(a, s.generator("occupancy").random(4))
    assert not np.array_equal(a, EpisodeStreams(7, 3).sub_generator("occupancy", 0).random(4))
    with pytest.raises(ValueError, match="key"):
        s.sub_generator("occupancy", -1)
