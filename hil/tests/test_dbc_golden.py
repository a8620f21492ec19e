"""The DBC wire contract against the golden frames, independently of the Rust code.

Every case of docs/can-golden.json (bytes hand-written in firmware-sim/firmware/tests/can_golden.rs and
checked there against the Rust encoder) is decoded with cantools from docs/asvm.dbc; each physical
value must match within half a scale step, and cantools must encode the values back to the same
bytes. Pure Python: needs cantools and pytest, no CAN interface.
"""

import json
import pathlib

import cantools
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
DBC = ROOT / "docs" / "asvm.dbc"
GOLDEN = ROOT / "docs" / "can-golden.json"
CASES = json.loads(GOLDEN.read_text())["cases"]


@pytest.fixture(scope="module")
def db():
    # strict (the default): overlapping signals or signals outside the frame are errors
    return cantools.database.load_file(str(DBC))


def test_golden_file_has_cases():
    assert len(CASES) >= 12


@pytest.mark.parametrize("case", CASES, ids=[c["name"] for c in CASES])
def test_golden_case_decodes_to_its_signals(db, case):
    msg = db.get_message_by_frame_id(case["id"])
    assert msg.name == case["message"]
    assert msg.is_fd, "every message of the protocol is CAN FD"
    data = bytes.fromhex(case["data_hex"])
    assert len(data) == msg.length

    decoded = msg.decode(data, decode_choices=False, scaling=True)
    assert set(decoded) == set(case["signals"]), "signal names"
    for name, expected in case["signals"].items():
        step = abs(msg.get_signal_by_name(name).scale)
        got = decoded[name]
        assert abs(got - expected) <= step / 2 + 1e-12, f"{name}: cantools {got}, golden {expected}"

    # and back: cantools' encoding of the physical values is the same bytes (reserved bits zero)
    encoded = msg.encode(case["signals"], scaling=True, padding=False, strict=True)
    assert encoded.hex().upper() == case["data_hex"]


def test_every_message_is_fd_with_brs_on_a_named_bus(db):
    names = set()
    for msg in db.messages:
        assert msg.is_fd, msg.name
        assert not msg.is_extended_frame, msg.name
        assert msg.frame_id <= 0x7FF, msg.name
        attrs = msg.dbc.attributes
        assert attrs["CANFD_BRS"].value == 1, msg.name
        assert attrs["AsvmBus"].value in (0, 1, 2), msg.name
        assert msg.length in (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64), msg.name
        names.add(msg.name)
    golden = {c["message"] for c in CASES}
    assert golden <= names
    # one golden case per kind of message (per-node messages share a layout)
    kinds = {n.rstrip("0123456789") for n in golden}
    for prefix in ("Feedback", "Emcy", "Heartbeat"):
        kinds = {prefix if k.startswith(prefix) else k for k in kinds}
    assert kinds == {
        "EStop", "Nmt", "ArmCommand", "BaseCommand", "Emcy", "Feedback", "ObjectPose",
        "Heartbeat", "FlashBegin", "FlashData", "FlashEnd", "FlashStatus",
    }


def test_estop_has_the_highest_priority(db):
    lowest = min(db.messages, key=lambda m: m.frame_id)
    assert lowest.name == "EStop" and lowest.frame_id == 0
