"""RoboSapien IR protocol: encoder/decoder round trip, frame timing against the spec, the LIRC definition."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from tasks.hardware import ir
from tasks.hardware.errors import DecodeError, UnknownCommandError

UNIT = 1e6 / 1200
LIRCD_CONF = Path(ir.__file__).parent / "lircd" / "robosapien.lircd.conf"


def test_table_holds_the_documented_codes():
    assert ir.COMMANDS == {"turn_right": 0x80, "walk_forward": 0x86, "walk_backward": 0x87, "turn_left": 0x88,
                           "stop": 0x8E, "step_forward": 0xA6, "step_backward": 0xA7, "step_right": 0xA0,
                           "step_left": 0xA8, "sleep": 0xA3, "wake_up": 0xB1, "noop": 0xEF}


@pytest.mark.parametrize("code", range(0x80, 0x100))
def test_round_trip_every_code(code):
    assert ir.decode(ir.encode(code)) == code


def test_round_trip_by_name():
    for name, code in ir.COMMANDS.items():
        assert ir.decode(ir.encode(name)) == code
        assert ir.command_name(code) == name


@pytest.mark.parametrize("code", range(0x80, 0x100, 7))
def test_frame_timing_matches_the_spec(code):
    t = ir.encode(code)
    assert len(t) == 17  # header mark + 8 x (gap, mark)
    assert t[0] == pytest.approx(8 * UNIT, abs=1)
    bits = [(code >> b) & 1 for b in range(7, -1, -1)]
    for i, bit in enumerate(bits):
        assert t[1 + 2 * i] == pytest.approx((4 if bit else 1) * UNIT, abs=1), f"gap of bit {7 - i}"
        assert t[2 + 2 * i] == pytest.approx(UNIT, abs=1), f"mark of bit {7 - i}"
    ones = bin(code).count("1")
    assert ir.frame_duration_us(t) == pytest.approx((8 + 8 + 4 * ones + (8 - ones)) * UNIT, abs=10)


def test_command_frames_last_22_5_to_40_ms_the_movements_up_to_30():
    durations = {n: ir.frame_duration_us(ir.encode(n)) / 1000 for n in ir.COMMANDS}
    assert all(22.49 <= d <= 40.0 for d in durations.values()), durations
    moves = ("walk_forward", "walk_backward", "turn_right", "turn_left", "stop")
    assert all(22.49 <= durations[n] <= 30.0 for n in moves), durations
    assert durations["noop"] == pytest.approx(37.5, abs=0.05)
    assert durations["walk_forward"] == pytest.approx(27.5, abs=0.05)
    assert ir.CARRIER_HZ == 39_200


def test_decoder_tolerates_20_percent_and_refuses_30():
    rng = np.random.default_rng(0)
    for code in range(0x80, 0x100):
        nominal = np.array(ir.encode(code), dtype=float)
        jitter = rng.uniform(-0.19, 0.19, nominal.shape)
        assert ir.decode(nominal * (1 + jitter)) == code
    bad = ir.encode(0x86)
    bad[0] = bad[0] * 1.3
    with pytest.raises(DecodeError, match="header"):
        ir.decode(bad)
    bad = ir.encode(0x86)
    bad[1] = 2.5 * UNIT  # neither a 0 gap nor a 1 gap
    with pytest.raises(DecodeError, match="bit 7"):
        ir.decode(bad)


def _off_by(k: int, factor: float) -> list[float]:
    """walk_forward's frame (0x86) with timing k scaled by `factor`."""
    frame = [float(x) for x in ir.encode(0x86)]
    frame[k] *= factor
    return frame


@pytest.mark.parametrize("k, what, match", [
    (2, "bit 7's mark", "bit 7: mark"),
    (1, "bit 7's one-gap", "bit 7: gap"),
    (3, "bit 6's zero-gap", "bit 6: gap"),
    (16, "bit 0's mark", "bit 0: mark"),
])
def test_decoder_refuses_every_kind_of_timing_30_percent_off(k, what, match):
    assert ir.decode(_off_by(k, 1.19)) == 0x86 and ir.decode(_off_by(k, 0.81)) == 0x86, what
    for factor in (1.3, 0.7):
        with pytest.raises(DecodeError, match=match):
            ir.decode(_off_by(k, factor))


@pytest.mark.parametrize("tolerance", [0.5, 0.6, -0.01])
def test_decoder_tolerance_must_keep_zero_and_one_gaps_apart(tolerance):
    with pytest.raises(ValueError, match="tolerance"):
        ir.decode(ir.encode(0x86), tolerance=tolerance)


@pytest.mark.parametrize("code", [0x06, 0x46, 0x7F])
def test_decoder_refuses_codes_whose_first_bit_is_0(code):
    frame = list(ir.encode(code | 0x80))
    frame[1] = round(UNIT)  # bit 7 sent as a 0
    with pytest.raises(DecodeError, match="first bit"):
        ir.decode(frame)


def test_decoder_refuses_malformed_frames():
    with pytest.raises(DecodeError, match="17 timings"):
        ir.decode(ir.encode(0x86)[:-1])
    zero_first = ir.encode(0x86)
    zero_first[1] = round(UNIT)  # first bit 0: not a RoboSapien code
    with pytest.raises(DecodeError, match="first bit"):
        ir.decode(zero_first)


@pytest.mark.parametrize("bad", ["jump", "WALK_FORWARD", "", 0x7F, 0x100, -1, True, 1.5, None])
def test_unknown_commands_are_refused(bad):
    with pytest.raises(UnknownCommandError):
        ir.encode(bad)


def test_unnamed_code_has_no_name():
    with pytest.raises(UnknownCommandError, match="0x81"):
        ir.command_name(0x81)


def _lircd_remote(text: str) -> tuple[dict[str, list[int]], dict[str, int]]:
    body = re.sub(r"#.*", "", text)
    params: dict[str, list[int]] = {}
    codes: dict[str, int] = {}
    in_codes = False
    for line in body.splitlines():
        words = line.split()
        if not words:
            continue
        if words[:2] == ["begin", "codes"]:
            in_codes = True
        elif words[:2] == ["end", "codes"]:
            in_codes = False
        elif in_codes:
            codes[words[0]] = int(words[1], 16)
        elif words[0] not in ("begin", "end", "name", "flags"):
            params[words[0]] = [int(w) for w in words[1:]]
    return params, codes


def test_lircd_definition_reproduces_the_encoder():
    params, codes = _lircd_remote(LIRCD_CONF.read_text())
    assert params["frequency"] == [39200]
    assert params["one"] == [833, 3333] and params["zero"] == [833, 833]
    assert set(codes) == set(ir.COMMANDS), "the LIRC keys are the table's command names"
    bits = params["bits"][0]
    for name, lirc_code in codes.items():
        # Replay the definition the way lircd transmits a SPACE_ENC remote: header, bits MSB first, trailing pulse.
        t = list(params["header"])
        for b in range(bits - 1, -1, -1):
            t += params["one"] if (lirc_code >> b) & 1 else params["zero"]
        t += params["ptrail"]
        # Mark/space pairs regroup into the RoboSapien frame; merge nothing, just compare entry by entry.
        assert len(t) == 17
        assert ir.decode(t) == ir.COMMANDS[name]
        assert np.allclose(t, ir.encode(name), atol=1.0), name


@pytest.mark.parametrize("text, code", [("walk_forward", 0x86), ("0xEF", 0xEF), ("0xb1", 0xB1), ("a3h", 0xA3),
                                        (" stop ", 0x8E), ("0xC4", 0xC4)])
def test_typed_commands_are_names_or_raw_codes(text, code):
    assert ir.parse_command(text) == code


@pytest.mark.parametrize("text", ["0x7F", "0x100", "0xzz", "dance", ""])
def test_typed_commands_outside_the_range_are_refused(text):
    with pytest.raises(UnknownCommandError):
        ir.parse_command(text)


def test_describe_names_known_codes_only():
    assert ir.describe(0xEF) == "noop (0xef)"
    assert ir.describe(0xC4) == "0xc4"
