"""The mission ground station's identities: one MAVLink source per vehicle link."""

from __future__ import annotations

import pytest

from protocol.ids import (
    AUTOPILOT_COMPID,
    COMPANION_COMPID,
    GCS_COMPID,
    MAX_DRONES,
    gcs_compid_of,
)

pytestmark = pytest.mark.unit


def test_every_link_has_its_own_component_id_clear_of_the_others() -> None:
    ids = [gcs_compid_of(k) for k in range(MAX_DRONES)]
    assert len(set(ids)) == MAX_DRONES
    assert not set(ids) & {0, AUTOPILOT_COMPID, GCS_COMPID, COMPANION_COMPID}
    assert all(2 <= c <= 253 for c in ids)
    assert ids[:3] == [189, 188, 187]


def test_no_link_beyond_the_drones() -> None:
    with pytest.raises(ValueError, match="drone number"):
        gcs_compid_of(MAX_DRONES)
