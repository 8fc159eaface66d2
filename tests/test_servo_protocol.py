"""Feetech SMS/STS protocol: packets against the protocol manual, the stream parser, registers, the map file."""

from __future__ import annotations

import math
import tomllib

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from headdesign.errors import HeadDesignError, InputError
from headdesign.servo.protocol import (
    ACTION, BROADCAST_ID, PING, READ, SYNC_WRITE, WRITE, Packet, PacketParser, ProtocolError, Register, RegisterMapError,
    StatusError, build_action, build_packet, build_ping, build_read, build_reg_write, build_status, build_sync_write,
    build_write, build_write_register, checksum, load_register_map,
)


@pytest.fixture(scope="module")
def regmap(root):
    return load_register_map(root / "studies" / "servos" / "registers_sms_sts.toml")


def reg(name="r", address=0, size=2, signed=False, lo=0, hi=None, scale=1.0, sign_bit=None, access="rw"):
    if hi is None:
        hi = (1 << (8 * size)) - 1 if not signed else (1 << (sign_bit or 8 * size - 1)) - 1
    return Register(name, address, size, "ram", access, signed, lo, hi, "count", scale, sign_bit)


# --------------------------------------------------------------------------------------------
# Known vectors
# --------------------------------------------------------------------------------------------
# Every vector is an example of the Feetech "SCS communication protocol" manual
# (http://doc.feetech.cn/#/prodinfodownload?srcType=FT-SCS-Protocol-41ad23fe8a244712ba160b93),
# section 4: 4.1 Example 1 (PING and its reply), 4.2 Example 2 (READ present position 0x38 and
# the reply 0x0518 = 1304), 4.3 Examples 3 and 4 (broadcast WRITE of ID 1 to address 5; WRITE of
# position 2048, time 0, speed 1000 at 0x2A), 4.4 Example 5 (REG_WRITE), 4.5 Example 6 (ACTION),
# 4.6 Example 7 (SYNC_WRITE to IDs 1..4).
DOC_SYNC_WRITE = "FF FF FE 20 83 2A 06 01 00 08 00 00 E8 03 02 00 08 00 00 E8 03 03 00 08 00 00 E8 03 04 00 08 00 00 E8 03 58"
GOAL_2048_SPEED_1000 = bytes.fromhex("00 08 00 00 E8 03")


def test_checksum_of_the_manual_ping():
    assert checksum(bytes((0x01, 0x02, 0x01))) == 0xFB  # ~(1 + 2 + 1) & 0xFF
    assert checksum(bytes((0x01, 0x04, 0x00, 0x18, 0x05))) == 0xDD


@pytest.mark.parametrize("packet, expected", [
    (lambda: build_ping(1), "FF FF 01 02 01 FB"),
    (lambda: build_status(1, 0), "FF FF 01 02 00 FC"),
    (lambda: build_read(1, (0x38, 2)), "FF FF 01 04 02 38 02 BE"),
    (lambda: build_status(1, 0, bytes((0x18, 0x05))), "FF FF 01 04 00 18 05 DD"),
    (lambda: build_write(BROADCAST_ID, 5, bytes((1,))), "FF FF FE 04 03 05 01 F4"),
    (lambda: build_write(1, 0x2A, GOAL_2048_SPEED_1000), "FF FF 01 09 03 2A 00 08 00 00 E8 03 D5"),
    (lambda: build_reg_write(10, 0x2A, GOAL_2048_SPEED_1000), "FF FF 0A 09 04 2A 00 08 00 00 E8 03 CB"),
    (lambda: build_action(), "FF FF FE 02 05 FA"),
    (lambda: build_sync_write(0x2A, 6, {i: GOAL_2048_SPEED_1000 for i in (1, 2, 3, 4)}), DOC_SYNC_WRITE),
])
def test_packets_match_the_protocol_manual(packet, expected):
    assert packet() == bytes.fromhex(expected)


def test_manual_read_reply_decodes_to_1304(regmap):
    [pkt] = PacketParser().feed(bytes.fromhex("FF FF 01 04 00 18 05 DD"))
    assert (pkt.id, pkt.instruction_or_error, pkt.error) == (1, 0, StatusError(0))
    assert regmap["present_position"].decode(pkt.params) == 1304


def test_build_read_takes_a_register(regmap):
    assert build_read(1, regmap["present_position"]) == bytes.fromhex("FF FF 01 04 02 38 02 BE")


def test_build_write_register(regmap):
    assert build_write_register(1, regmap["goal_position"], 2048) == build_write(1, 0x2A, bytes((0x00, 0x08)))
    with pytest.raises(ValueError, match="present_position is read-only"):
        build_write_register(1, regmap["present_position"], 0)
    with pytest.raises(ValueError, match="lock"):
        build_write_register(1, regmap["lock"], 2)


@pytest.mark.parametrize("call, match", [
    (lambda: build_packet(0xFF, PING), "servo_id"),
    (lambda: build_packet(1, 0x100), "instruction"),
    (lambda: build_packet(1, WRITE, bytes(254)), "too long"),
    (lambda: build_status(BROADCAST_ID, 0), "servo_id"),
    (lambda: build_read(BROADCAST_ID, (0x38, 2)), "broadcast"),
    (lambda: build_read(1, (0x38, 0)), "length"),
    (lambda: build_read(1, (0xFF, 2)), "past the end"),
    (lambda: build_write(1, 0x2A, b""), "length"),
    (lambda: build_sync_write(0x2A, 2, {}), "at least one"),
    (lambda: build_sync_write(0x2A, 2, {1: b"\x00"}), "servo 1"),
    (lambda: build_sync_write(0x2A, 2, {BROADCAST_ID: b"\x00\x00"}), "servo_id"),
    (lambda: build_sync_write(0x2A, 6, {i: bytes(6) for i in range(40)}), "too long"),
])
def test_builders_refuse_bad_arguments(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_protocol_error_is_a_headdesign_error_and_map_error_an_input_error():
    assert issubclass(ProtocolError, HeadDesignError) and not issubclass(ProtocolError, InputError)
    assert issubclass(RegisterMapError, InputError)


# --------------------------------------------------------------------------------------------
# Parser
# --------------------------------------------------------------------------------------------
packets = st.tuples(st.integers(0, 0xFD), st.integers(0, 0xFF), st.binary(max_size=253))


@given(packets)
def test_round_trip_one_packet(p):
    sid, code, params = p
    raw = build_packet(sid, code, params)
    assert raw[3] == len(params) + 2 and raw[-1] == checksum(raw[2:-1])
    parser = PacketParser()
    assert parser.feed(raw) == [Packet(sid, code, params, raw)]
    assert parser.pending == 0 and parser.checksum_errors == 0 and parser.discarded_bytes == 0


@settings(max_examples=60)
@given(st.lists(packets, min_size=1, max_size=6), st.binary(max_size=40).map(lambda b: b.replace(b"\xff", b"")),
       st.lists(st.integers(1, 40), min_size=1), st.booleans())
def test_round_trip_a_stream_with_garbage_fed_in_pieces(ps, garbage, cuts, status):
    build = build_status if status else build_packet
    raws = [build(*p) for p in ps]
    stream = garbage + b"".join(raws)
    parser, got, i, k = PacketParser(), [], 0, 0
    while i < len(stream):
        n = cuts[k % len(cuts)]
        got += parser.feed(stream[i:i + n])
        i, k = i + n, k + 1
    assert [g.raw for g in got] == raws
    assert [(g.id, g.instruction_or_error, g.params) for g in got] == ps
    assert parser.discarded_bytes == len(garbage) and parser.checksum_errors == 0 and parser.pending == 0


def test_resync_after_garbage_containing_header_bytes():
    a, b = build_write(1, 0x2A, b"\x00\x08"), build_status(2, 0x20, b"\xff\xff\x01")
    garbage = b"\x00\xff\x13\xff\xff\xff"  # a lone 0xFF, then FF FF FF: a header whose ID would be 0xFF
    parser = PacketParser()
    got = [pkt for byte in garbage + a + b"\x42" + b for pkt in parser.feed(bytes((byte,)))]
    assert [g.raw for g in got] == [a, b]
    assert got[1].error == StatusError.OVERLOAD and got[1].params == b"\xff\xff\x01"
    assert parser.checksum_errors == 0


def test_split_packet_waits_for_its_last_byte():
    raw = build_read(3, (0x38, 8))
    parser = PacketParser()
    assert parser.feed(raw[:2]) == [] and parser.feed(raw[2:5]) == [] and parser.feed(raw[5:-1]) == []
    assert parser.pending == len(raw) - 1
    [pkt] = parser.feed(raw[-1:])
    assert (pkt.id, pkt.instruction_or_error, pkt.params) == (3, READ, bytes((0x38, 8)))


@pytest.mark.parametrize("index", [2, 4, 5, 6, 7, 8])  # ID, instruction, parameters, checksum
def test_a_corrupted_byte_is_rejected_and_the_next_packet_still_parsed(index):
    bad = bytearray(build_write(1, 0x2A, b"\x00\x08"))
    bad[index] ^= 0x01
    good = build_ping(2)
    parser = PacketParser()
    assert parser.feed(bytes(bad) + good) == [Packet(2, PING, b"", good)]
    assert parser.checksum_errors == 1


def test_corrupted_length_does_not_swallow_the_next_packet_for_good():
    bad = bytearray(build_ping(1))
    bad[3] = 0x40  # LEN now announces 62 more bytes
    good = build_status(1, 0, b"\x01\x02")
    parser = PacketParser()
    assert parser.feed(bytes(bad) + good) == []  # still waiting for the false packet's bytes
    assert [p.raw for p in parser.resync()] == [good]  # a driver's timeout gives up on it


def test_bad_length_byte_resynchronises():
    parser = PacketParser()
    good = build_ping(7)
    assert [p.raw for p in parser.feed(b"\xff\xff\x01\x01" + good)] == [good]


@given(packets, st.integers(0, 10_000))
def test_any_single_byte_corruption_never_yields_a_wrong_packet(p, where):
    raw = bytearray(build_packet(*p))
    i = 2 + where % (len(raw) - 2)
    raw[i] ^= 1 << (where % 8)
    parser = PacketParser()
    got = parser.feed(bytes(raw)) + parser.resync()
    assert all(g.raw != build_packet(*p) for g in got)
    assert all(checksum(g.raw[2:-1]) == g.raw[-1] for g in got)


# --------------------------------------------------------------------------------------------
# Registers
# --------------------------------------------------------------------------------------------
def test_two_byte_sign_magnitude():
    r = reg(size=2, signed=True, lo=-32767, hi=32767)
    assert r.sign_bit == 15
    assert r.encode(-5) == b"\x05\x80" and r.encode(5) == b"\x05\x00" and r.encode(2048) == b"\x00\x08"
    assert r.decode(b"\x05\x80") == -5 and r.decode(b"\x00\x08") == 2048
    assert r.decode(b"\x00\x80") == 0  # negative zero
    assert r.encode(-32767) == b"\xff\xff"


def test_sign_bit_below_the_top(regmap):
    load = regmap["present_load"]
    assert load.sign_bit == 10
    assert load.encode(-100) == (100 | 1 << 10).to_bytes(2, "little") and load.decode(b"\x64\x04") == -100
    with pytest.raises(ProtocolError, match="above sign bit 10"):
        load.decode(b"\x00\x08")


def test_unsigned_and_one_byte():
    r2, r1 = reg(size=2), reg(size=1)
    assert r2.encode(0xBEEF) == b"\xef\xbe" and r2.decode(b"\xef\xbe") == 0xBEEF
    assert r1.encode(200) == b"\xc8" and r1.decode(b"\xc8") == 200


@pytest.mark.parametrize("data", [b"", b"\x00", b"\x00\x00\x00"])
def test_decode_wrong_length(data):
    with pytest.raises(ProtocolError, match="expected 2"):
        reg(size=2).decode(data)


def test_encode_range_errors():
    r = reg(name="goal", size=2, signed=True, lo=-100, hi=100)
    with pytest.raises(ValueError, match=r"goal: raw value 101 outside -100\.\.100"):
        r.encode(101)
    with pytest.raises(ValueError, match="integer"):
        r.encode(1.5)


@given(st.data())
def test_every_shipped_register_round_trips(regmap, data):
    r = data.draw(st.sampled_from(sorted(regmap.registers.values(), key=lambda g: g.name)))
    raw = data.draw(st.integers(r.min, r.max))
    assert len(r.encode(raw)) == r.size and r.decode(r.encode(raw)) == raw
    assert r.to_raw(r.from_raw(raw)) == raw


def test_to_raw_and_from_raw_in_si(regmap):
    pos = regmap["goal_position"]
    assert pos.scale == pytest.approx(2 * math.pi / 16384)
    assert pos.to_raw(math.pi) == 8192 and pos.to_raw(-math.pi / 2) == -4096
    assert pos.from_raw(16384) == pytest.approx(2 * math.pi)
    assert regmap["present_current"].from_raw(100) == pytest.approx(0.65)  # 6.5 mA per count
    assert regmap["torque_limit"].to_raw(0.5) == 500


def test_gain_scale_matches_the_servo_model_firmware_units(root, regmap):
    from headdesign.servo import load_servo_model

    fw = load_servo_model(root / "studies" / "servos" / "ht_s_4315.toml").firmware
    kp, ki, kd = 2.0, 0.5, 0.01  # SI gains
    expected = fw.to_registers(kp, ki, kd)
    got = {"Kp": regmap["p_gain"].to_raw(kp), "Ki": regmap["i_gain"].to_raw(ki), "Kd": regmap["d_gain"].to_raw(kd)}
    assert got == expected


@pytest.mark.parametrize("value", [4 * math.pi * 8, -4 * math.pi * 8, math.nan, math.inf])
def test_to_raw_range_errors_name_the_register_and_range(regmap, value):
    with pytest.raises(ValueError, match=r"goal_position: .*-32767\.\.32767|goal_position: value must be a finite"):
        regmap["goal_position"].to_raw(value)


def test_to_raw_rounds_to_the_nearest_count(regmap):
    r = regmap["torque_limit"]
    assert r.to_raw(0.0014) == 1 and r.to_raw(0.0016) == 2
    with pytest.raises(ValueError, match=r"torque_limit: 1\.1 is raw 1100, outside 0\.\.1000"):
        r.to_raw(1.1)


# --------------------------------------------------------------------------------------------
# The shipped map
# --------------------------------------------------------------------------------------------
# STS addresses of the Feetech SCServo SDK header SMS_STS.h (ftservo/FTServo_stm32HAL SCSLib/SMS_STS.h)
# and LeRobot's STS_SMS_SERIES_CONTROL_TABLE (huggingface/lerobot src/lerobot/motors/feetech/tables.py):
# (address, size, sign bit or None).
STS = {
    "id": (5, 1, None), "baud_rate": (6, 1, None), "min_angle_limit": (9, 2, None), "max_angle_limit": (11, 2, None),
    "max_torque": (16, 2, None), "position_offset": (31, 2, 11), "operating_mode": (33, 1, None),
    "torque_enable": (40, 1, None), "acceleration": (41, 1, None), "goal_position": (42, 2, 15), "goal_speed": (46, 2, 15),
    "torque_limit": (48, 2, None), "lock": (55, 1, None), "present_position": (56, 2, 15), "present_speed": (58, 2, 15),
    "present_load": (60, 2, 10), "present_voltage": (62, 1, None), "present_temperature": (63, 1, None), "moving": (66, 1, None), "present_current": (69, 2, None),
}
BRIEF = ["id", "baud_rate", "min_angle_limit", "max_angle_limit", "max_torque", "p_gain", "d_gain", "i_gain", "position_offset",
         "operating_mode", "torque_enable", "acceleration", "goal_position", "goal_speed", "torque_limit", "lock",
         "present_position", "present_speed", "present_load", "present_current", "moving"]


def test_shipped_map_loads_with_every_required_register(regmap):
    assert regmap.family == "feetech_sms_sts" and "not public" in regmap.source
    assert set(BRIEF) <= set(regmap.registers)
    assert regmap.required and all(n in regmap.registers for n in regmap.required)
    assert all(r.note for r in regmap.registers.values())


def test_shipped_map_has_no_overlaps(regmap):
    owner = {}
    for r in regmap.registers.values():
        for a in range(r.address, r.address + r.size):
            assert a not in owner, f"{r.name} overlaps {owner[a]} at {a}"
            owner[a] = r.name
    assert regmap.at(57).name == "present_position" and regmap.at(50) is None


@pytest.mark.parametrize("name", sorted(STS))
def test_shipped_map_keeps_the_sts_addresses(regmap, name):
    r = regmap[name]
    assert (r.address, r.size, r.sign_bit) == STS[name]


def test_gains_are_16_bit_eeprom_registers_clear_of_the_sts_table(regmap):
    for name in ("p_gain", "d_gain", "i_gain"):
        r = regmap[name]
        assert (r.size, r.area, r.access, r.signed, r.min, r.max) == (2, "eeprom", "rw", False, 0, 65535)
        assert r.address > 86 and "ASSUMPTION" in r.note
    assert regmap["lock"].area == "ram" and regmap["present_position"].access == "r"


def test_baud_rates(regmap):
    assert regmap.encode_baud(1_000_000) == 0 and regmap.encode_baud(115200) == 4
    with pytest.raises(ValueError, match="9600"):
        regmap.encode_baud(9600)


def test_driver_can_require_more_registers(root):
    path = root / "studies" / "servos" / "registers_sms_sts.toml"
    assert "goal_speed" in load_register_map(path, required=["goal_speed"]).required
    with pytest.raises(RegisterMapError) as info:
        load_register_map(path, required=["hardware_error_status"])
    assert info.value.field == "registers.hardware_error_status"


# --------------------------------------------------------------------------------------------
# Broken map files
# --------------------------------------------------------------------------------------------
def _toml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(value)


def _write_map(path, doc: dict):
    """Write a map dict back as TOML (what the loader reads: flat values, tables, tables of tables)."""
    lines = [f"{k} = {_toml(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    for k, v in doc.items():
        if not isinstance(v, dict):
            continue
        flat = {n: t for n, t in v.items() if not isinstance(t, dict)}
        if flat:
            lines += ["", f"[{k}]"] + [f"{_toml(n)} = {_toml(t)}" for n, t in flat.items()]
        for n, t in v.items():
            if isinstance(t, dict):
                lines += ["", f"[{k}.{_toml(n)}]"] + [f"{kk} = {_toml(vv)}" for kk, vv in t.items()]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


@pytest.fixture
def shipped_doc(root):
    with open(root / "studies" / "servos" / "registers_sms_sts.toml", "rb") as f:
        return tomllib.load(f)


def test_rewritten_map_loads(shipped_doc, tmp_path, regmap):
    m = load_register_map(_write_map(tmp_path / "map.toml", shipped_doc))
    assert m.registers == regmap.registers and m.baud_rates == regmap.baud_rates


def _drop(name):
    def edit(d):
        del d["registers"][name]
    return edit


def _set(name, key, value):
    def edit(d):
        d["registers"][name][key] = value
    return edit


def _pop(name, key):
    def edit(d):
        del d["registers"][name][key]
    return edit


def _top(key, value):
    def edit(d):
        d[key] = value
    return edit


@pytest.mark.parametrize("edit, field, reason", [
    (_drop("lock"), "registers.lock", "missing; the map's required"),
    (_drop("p_gain"), "registers.p_gain", "missing"),
    (_set("d_gain", "address", 97), "registers.d_gain.address", "overlaps registers.p_gain"),
    (_set("goal_speed", "address", 41), "registers.goal_speed.address", "overlaps registers.acceleration"),
    (_set("moving", "address", 61), "registers.moving.address", "overlaps registers.present_load"),
    (_set("lock", "size", 3), "registers.lock.size", "must be 1 or 2"),
    (_set("lock", "size", "1"), "registers.lock.size", "must be an integer"),
    (_set("lock", "colour", "red"), "registers.lock.colour", "unknown field"),
    (_set("lock", "area", "flash"), "registers.lock.area", "eeprom"),
    (_set("lock", "access", "w"), "registers.lock.access", "\"r\" or \"rw\""),
    (_set("lock", "signed", 0), "registers.lock.signed", "true or false"),
    (_set("lock", "sign_bit", 7), "registers.lock.sign_bit", "only for signed"),
    (_set("goal_position", "sign_bit", 16), "registers.goal_position.sign_bit", "1..15"),
    (_set("lock", "min", 2), "registers.lock.min", "<= max"),
    (_set("max_torque", "max", 70000), "registers.max_torque.max", "2-byte unsigned register (0..65535)"),
    (_set("lock", "max", 256), "registers.lock.max", "1-byte unsigned"),
    (_set("present_load", "min", -1024), "registers.present_load.min", "sign bit 10"),
    (_set("id", "min", -1), "registers.id.min", "does not fit"),
    (_set("id", "address", 256), "registers.id.address", "0..255"),
    (_set("max_torque", "address", 255), "registers.max_torque.address", "runs past address 255"),
    (_set("id", "scale", 0.0), "registers.id.scale", "must be in 1e-09..1e+06"),
    (_set("id", "unit", " "), "registers.id.unit", "say what"),
    (_pop("id", "scale"), "registers.id.scale", "missing"),
    (_top("colour", "red"), "colour", "unknown field"),
    (_top("schema_version", 2), "schema_version", "unsupported version"),
    (_top("required", "lock"), "required", "list of register names"),
    (_top("source", ""), "source", "must not be empty"),
    (lambda d: d.pop("family"), "family", "missing"),
    (lambda d: d["registers"].__setitem__("Bad-Name", dict(d["registers"]["lock"])), "registers.Bad-Name", "lower-case"),
    (lambda d: d["baud_rates"].__setitem__("fast", 1), "baud_rates.fast", "bit/s"),
    (lambda d: d["baud_rates"].__setitem__("9600", 8), "baud_rates.9600", "outside registers.baud_rate's range"),
    (lambda d: d["baud_rates"].__setitem__("9600", 7), "baud_rates.9600", "already stands for"),
])
def test_broken_map_files_name_file_and_field(shipped_doc, tmp_path, edit, field, reason):
    edit(shipped_doc)
    path = _write_map(tmp_path / "broken.toml", shipped_doc)
    with pytest.raises(RegisterMapError) as info:
        load_register_map(path)
    e = info.value
    assert (e.file, e.field) == (str(path), field), str(e)
    assert reason in e.reason, str(e)
    assert str(e).startswith(f"{path}: {field}: ")


@pytest.mark.parametrize("text, reason", [("schema_version = ", "TOML syntax error"), (None, "file not found")])
def test_unreadable_map_files(tmp_path, text, reason):
    path = tmp_path / "m.toml"
    if text is not None:
        path.write_text(text)
    with pytest.raises(RegisterMapError, match=reason) as info:
        load_register_map(path)
    assert info.value.file == str(path)


def test_register_dataclass_checks_itself():
    with pytest.raises(ValueError, match="size"):
        reg(size=4)
    with pytest.raises(ValueError, match="min <= max"):
        Register("r", 0, 1, "ram", "rw", False, 0, 300, "count", 1.0)
    assert reg(size=2, signed=True, sign_bit=10).representable == (-1023, 1023)


def test_sync_write_packet_parses_back():
    raw = build_sync_write(0x2A, 2, {1: b"\x00\x08", 3: b"\xff\x0f"})
    [pkt] = PacketParser().feed(raw)
    assert (pkt.id, pkt.instruction_or_error) == (BROADCAST_ID, SYNC_WRITE)
    assert pkt.params == bytes((0x2A, 2, 1, 0x00, 0x08, 3, 0xFF, 0x0F))
    assert build_action()[4] == ACTION
