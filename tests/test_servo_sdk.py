"""The emulator against a client nobody here wrote: Feetech's own Python SDK (``scservo_sdk``,
from ``ftservo-python-sdk``), over the emulator's pseudo-terminal — ping, read, write, sync
write, REG_WRITE + ACTION and SYNC_READ, the register map's read-only registers, and the EEPROM
that survives a power cycle."""

from __future__ import annotations

import pytest

from headdesign.servo import EmulatedServo, Emulator, PtyServer, ServoLoad, load_register_map, load_servo_model

from conftest import STUDIES

import scservo_sdk as sdk  # noqa: E402  (ftservo-python-sdk, a test dependency)


@pytest.fixture(scope="module")
def model():
    return load_servo_model(STUDIES / "servos" / "ht_s_4315.toml")


@pytest.fixture(scope="module")
def rmap(model):
    return load_register_map(model.register_map)


@pytest.fixture
def bus(model, rmap):
    servos = [EmulatedServo(i, rmap, model, ServoLoad("tilt", 0.02, 0.0, 0.0)) for i in (1, 2, 3)]
    with PtyServer(Emulator(servos)) as srv:
        port = sdk.PortHandler(srv.path)
        assert port.openPort() and port.setBaudRate(1_000_000)
        yield sdk.sms_sts(port), servos, rmap
        port.closePort()


def _ok(result, error=0):
    assert result == sdk.COMM_SUCCESS, result
    assert error == 0, error


def test_ping_read_and_write(bus):
    ph, servos, rmap = bus
    model_number, result, error = ph.ping(2)
    _ok(result, error)
    assert model_number == EmulatedServo.MODEL_NUMBER
    volts, result, error = ph.read1ByteTxRx(2, rmap.registers["present_voltage"].address)
    _ok(result, error)
    assert volts * rmap.registers["present_voltage"].scale == pytest.approx(12.0)
    celsius, result, error = ph.read1ByteTxRx(2, rmap.registers["present_temperature"].address)
    _ok(result, error)
    assert celsius == 25  # a servo at room temperature
    assert ph.ping(9)[1] != sdk.COMM_SUCCESS  # nobody there
    pos = rmap.registers["present_position"]
    value, result, error = ph.read2ByteTxRx(1, pos.address)
    _ok(result, error)
    assert value == servos[0].peek("present_position") == 8192
    goal = rmap.registers["goal_position"]
    _ok(*ph.write2ByteTxRx(3, goal.address, 9000))
    assert servos[2].peek("goal_position") == 9000
    data, result, error = ph.readTxRx(3, goal.address, 2)
    _ok(result, error)
    assert data[0] | data[1] << 8 == 9000


def test_sync_write_reaches_every_servo(bus):
    ph, servos, rmap = bus
    goal = rmap.registers["goal_position"]
    gw = sdk.GroupSyncWrite(ph, goal.address, 2)
    for sid, v in ((1, 8000), (2, 8100), (3, 8200)):
        assert gw.addParam(sid, [v & 0xFF, v >> 8])
    assert gw.txPacket() == sdk.COMM_SUCCESS
    # No reply to a broadcast: read back (the emulator answers requests in order).
    assert [ph.read2ByteTxRx(sid, goal.address)[0] for sid in (1, 2, 3)] == [8000, 8100, 8200]


def test_reg_write_waits_for_action(bus):
    ph, servos, rmap = bus
    goal = rmap.registers["goal_position"]
    _ok(*ph.regWriteTxRx(1, goal.address, 2, [0x40, 0x1F]))  # 8000, held until ACTION
    assert ph.read2ByteTxRx(1, goal.address)[0] == 8192
    ph.action(sdk.BROADCAST_ID)
    assert ph.read2ByteTxRx(1, goal.address)[0] == 8000


def test_sync_read_answers_in_order(bus):
    ph, servos, rmap = bus
    pos = rmap.registers["present_position"]
    gr = sdk.GroupSyncRead(ph, pos.address, 2)
    for sid in (1, 2, 3):
        assert gr.addParam(sid)
    assert gr.txRxPacket() == sdk.COMM_SUCCESS
    for sid in (1, 2, 3):
        assert gr.isAvailable(sid, pos.address, 2)[0]
        assert gr.getData(sid, pos.address, 2) == 8192


def test_read_only_registers_keep_their_value(bus):
    ph, servos, rmap = bus
    pos = rmap.registers["present_position"]
    assert pos.access == "r"
    ph.write2ByteTxRx(1, pos.address, 1234)
    assert ph.read2ByteTxRx(1, pos.address)[0] == 8192


def test_the_eeprom_survives_a_power_cycle_and_ram_does_not(bus):
    ph, servos, rmap = bus
    lock, kp, goal = (rmap.registers[n] for n in ("lock", "p_gain", "goal_position"))
    _ok(*ph.write1ByteTxRx(2, lock.address, 0))
    _ok(*ph.write2ByteTxRx(2, kp.address, 4321))
    _ok(*ph.write1ByteTxRx(2, lock.address, 1))
    _ok(*ph.write2ByteTxRx(2, goal.address, 9000))
    servos[1].power_cycle()
    assert ph.read2ByteTxRx(2, kp.address)[0] == 4321
    assert ph.read1ByteTxRx(2, lock.address)[0] == 1
    assert ph.read2ByteTxRx(2, goal.address)[0] == servos[1].peek("present_position")  # the goal is where it stands


class _Capture(sdk.PortHandler):
    """A port that keeps what the SDK sends and answers nothing."""

    def __init__(self):
        super().__init__("capture")
        self.sent = []

    def clearPort(self):
        pass

    def writePort(self, packet):
        self.sent.append(bytes(packet))
        return len(packet)

    def readPort(self, length):
        return []


def test_the_driver_frames_every_instruction_as_the_sdk_does():
    """The packets the driver builds for block writes, REG_WRITE, ACTION, SYNC_WRITE and
    SYNC_READ are the SDK's, byte for byte."""
    from headdesign.servo import protocol as P

    port = _Capture()
    ph = sdk.sms_sts(port)
    ph.writeTxOnly(3, 96, 6, [1, 2, 3, 4, 5, 6])
    ph.regWriteTxOnly(2, 42, 2, [0x40, 0x1F])
    ph.action(sdk.BROADCAST_ID)
    gw = sdk.GroupSyncWrite(ph, 42, 2)
    for sid, v in ((1, 8000), (2, 8100), (3, 8200)):
        gw.addParam(sid, [v & 0xFF, v >> 8])
    gw.txPacket()
    gr = sdk.GroupSyncRead(ph, 96, 6)
    for sid in (1, 2, 3):
        gr.addParam(sid)
    gr.txPacket()
    ours = [P.build_write(3, 96, bytes([1, 2, 3, 4, 5, 6])), P.build_reg_write(2, 42, bytes([0x40, 0x1F])), P.build_action(),
            P.build_sync_write(42, 2, {sid: v.to_bytes(2, "little") for sid, v in ((1, 8000), (2, 8100), (3, 8200))}),
            P.build_sync_read(96, 6, [1, 2, 3])]
    assert port.sent == ours
