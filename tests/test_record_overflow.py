"""A corrupt or crafted track record whose values run far past the motor range (to int64 and beyond)
is refused by both decoders with the corrupt-record error, never decoded or let overflow."""

import pytest

from keyclone.errors import InputError
from keyclone.library import encoding as enc
from keyclone.library import entropy


@pytest.mark.parametrize("big", [4096 + 10, 2**40, 2**62])
@pytest.mark.parametrize("reference", [False, True])
def test_values_beyond_the_motor_range_are_refused(big, reference):
    frames = tuple([(0, 5)] * 6)
    values = tuple([(2048, big)] + [(2048, 2048)] * 5)
    blob = bytes([enc.EXTENDED]) + entropy.encode_body_reference(66667, 5, 1, frames, values, entropy.PRIORS_V4)
    with pytest.raises(InputError, match="action record is corrupt"):
        enc.decode_tracks(blob, "x", reference=reference)


def test_the_same_record_in_range_decodes():  # (so the refusals above are about the values)
    frames = tuple([(0, 5)] * 6)
    values = tuple([(2048, 3000)] + [(2048, 2048)] * 5)
    blob = bytes([enc.EXTENDED]) + entropy.encode_body_reference(66667, 5, 1, frames, values, entropy.PRIORS_V4)
    for reference in (False, True):
        assert enc.decode_tracks(blob, "x", reference=reference).values[0].tolist() == [2048, 3000]
