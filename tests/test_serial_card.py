"""The serial card: frame decoder (fuzzed), pyserial driver over a real pty, and the bench-sim rig."""

import json
import math
import time

import numpy as np
import pytest
from click.testing import CliRunner

from drivers.card_emulator import CardEmulator
from drivers.serial_card import SerialCard
from hil.cli.main import main
from hil.record.mcap_read import read_run
from hil.rig.interface import RawSample, Status
from drivers.serial_frames import FRAME_LEN, FrameDecoder, FrameEncoder, FrameFormat
from tests.conftest import PROFILES, hil_argv

FMT = FrameFormat()
# single-bit correction on (off by default), the encoder steps of the thesis rig's 1 deg per frame
FIX = FrameFormat(correct_single_bit=True, max_encoder_step_counts=(56_889, 20_480))
BENCH_SIM = PROFILES / "rigs" / "bench-sim.toml"


def frames(n, fmt=FMT, start=0):
    enc = FrameEncoder(fmt)
    return [
        enc.encode(start + i, (0.01 * i, -0.02 * i, 1.5), (1000 + i, -7 - i), 0) for i in range(n)
    ]


@pytest.mark.parametrize("order", ["little", "big"])
def test_round_trip_in_either_byte_order(order):
    fmt = FrameFormat(byte_order=order, sync=0x55AA, gyro_lsb_dps=1e-4)
    raw = frames(3, fmt)
    assert all(len(f) == FRAME_LEN for f in raw)
    out = FrameDecoder(fmt).feed(b"".join(raw))
    assert [f.seq for f in out] == [0, 1, 2]
    assert out[2].gyro_dps == pytest.approx((0.02, -0.04, 1.5)) and out[2].encoder_counts == (
        1002,
        -9,
    )


def test_resynchronizes_after_garbage_and_corruption_and_counts_it():
    raw = frames(10)
    bad = bytearray(raw[3])
    bad[10] ^= 0x41  # two flipped bits: the CRC rejects it (one would be corrected)
    stream = (
        b"\x00\x5a\xa5junk"
        + raw[0]
        + raw[1]
        + b"\xa5"
        + raw[2]
        + bytes(bad)
        + b"".join(raw[4:8])
        + raw[9]
    )  # frame 8 lost
    dec = FrameDecoder(FMT)
    got = []
    for i in range(0, len(stream), 7):  # arriving in pieces
        got += dec.feed(stream[i : i + 7])
    assert [f.seq for f in got] == [0, 1, 2, 4, 5, 6, 7, 9]
    assert dec.crc_errors >= 1 and dec.sequence_gaps == 2 and dec.garbage_bytes >= 7


def test_single_bit_errors_are_corrected_and_double_bit_errors_rejected():
    raw = frames(1)[0]
    corrected = 0
    for bit in range(2 * 8, 28 * 8):  # every bit of seq..crc
        b = bytearray(raw)
        b[bit // 8] ^= 1 << (bit % 8)
        dec = FrameDecoder(FIX)
        (f,) = dec.feed(bytes(b))
        assert f.encoder_counts == (1000, -7) and f.gyro_dps == pytest.approx((0.0, 0.0, 1.5))
        corrected += dec.corrected
    assert corrected == 26 * 8
    assert FrameDecoder(FMT).feed(bytes(b)) == []  # off by default: a bad CRC is a lost frame
    dec = FrameDecoder(FIX)
    rng = np.random.default_rng(1)
    for _ in range(2000):
        b = bytearray(raw)
        i, j = rng.choice(np.arange(16, 28 * 8), 2, replace=False)
        b[i // 8] ^= 1 << (i % 8)
        b[j // 8] ^= 1 << (j % 8)
        assert dec.feed(bytes(b)) == []  # distance 4: two flips are never "corrected"


def test_a_million_random_bytes_never_raise_nor_give_a_frame_with_a_bad_crc():
    rng = np.random.default_rng(42)
    noise = rng.integers(0, 256, 10**6, dtype=np.uint8).tobytes()
    valid = frames(200)
    # valid frames scattered through the noise, some cut by it
    stream = bytearray()
    pos = 0
    for i, f in enumerate(valid):
        take = int(rng.integers(0, 9000))
        stream += noise[pos : pos + take]
        pos += take
        stream += f if i % 5 else f[: int(rng.integers(1, FRAME_LEN))]
    stream += noise[pos:]
    stream = bytes(stream)
    strict = FrameFormat(correct_single_bit=False)  # here: only exact CRC-valid windows
    dec = FrameDecoder(strict)
    enc = FrameEncoder(strict)
    got = []
    for i in range(0, len(stream), 4096):
        got += dec.feed(stream[i : i + 4096])
    corrected = FrameDecoder(FIX)
    for i in range(0, len(stream), 4096):  # with correction on: never raises, frames CRC-valid
        for f in corrected.feed(stream[i : i + 4096]):
            frame = enc.encode(f.seq, f.gyro_dps, f.encoder_counts, f.status)
            assert FrameDecoder(strict).feed(frame)
    # every frame yielded is a 28-byte window of the input whose CRC checks: re-encoding its
    # values reproduces bytes that occur in the stream (a CRC-valid accident of the noise, 1 in
    # 65536 per sync candidate, is still a valid frame)
    for f in got:
        assert enc.encode(f.seq, f.gyro_dps, f.encoder_counts, f.status) in stream
    complete = {f.seq for f in got} & {i for i in range(200) if i % 5}
    assert len(complete) >= 150  # the whole frames are found (a few are overlapped by cut ones)
    assert dec.crc_errors > 0 and dec.garbage_bytes > 0.9e6


def test_the_driver_reads_the_emulator_through_a_real_pty():
    emu = CardEmulator(FMT)
    card = SerialCard(emu.port, 921600, FMT, read_timeout_s=0.05)
    try:
        s = RawSample()
        emu.send((0.1, 0.2, -0.3), (123456, -654321))
        card.fill(s)
        assert s.gyro_dps.tolist() == pytest.approx([0.1, 0.2, -0.3])
        assert s.encoder_counts.tolist() == [123456, -654321] and s.status == 0
        for i in range(5):  # several frames since the last tick: the newest wins
            emu.send((float(i), 0.0, 0.0), (i, i))
        time.sleep(0.05)  # the pty delivers asynchronously (~50 us each)
        card.fill(s)
        assert s.gyro_dps[0] == 4.0
        s.status = 0
        card.fill(s)  # nothing new: previous values kept, flagged stale
        assert (
            s.gyro_dps[0] == 4.0
            and s.status & Status.GYRO_STALE
            and s.status & Status.ENCODER_STALE
        )
        assert card.stats()["frames"] == 6 and card.stats()["stale_ticks"] == 1
    finally:
        card.close()
        emu.close()


def run_bench_sim(tmp_path, *extra, rig=BENCH_SIM, duration="10"):
    log = tmp_path / "bs.mcap"
    argv = hil_argv("run --rig", rig, "--axis az --profile yaw-1hz --duration", duration)
    res = CliRunner().invoke(main, argv + hil_argv("--json --log", log, *extra))
    out = json.loads(res.stdout.splitlines()[0]) if res.stdout.strip() else None
    return res, out, log


def test_bench_sim_runs_through_the_pty_with_zero_crc_errors(tmp_path):
    res, out, log = run_bench_sim(tmp_path)
    assert res.exit_code == 0, res.output
    serial = out["rig"]["serial"]
    assert serial["crc_errors"] == 0 and serial["sequence_gaps"] == 0
    assert serial["frames"] >= 11000  # zeroing (1 s) + 10 s, one frame per tick
    assert 15 <= out["stabilization_std_urad"] <= 60  # the same loop as the simulated rig
    assert json.loads(read_run(log)[1]["rig"]["diagnostics"])["serial"]["crc_errors"] == 0


def test_bench_sim_survives_one_percent_corrupted_bytes(tmp_path):
    # 1 % of bytes with a flipped bit hits 25 % of the frames; single-bit correction (turned on
    # here) repairs most (28 * 1 % * 0.99^27 = 21 % of frames), so ~4 % are lost. Repaired
    # frames count toward the CRC-burst limit like lost ones (a repair is a guess): a rig that
    # accepts such a link says so with a limit above its ~25 % of error ticks.
    rig = tmp_path / "rig.toml"
    rig.write_text(
        BENCH_SIM.read_text().replace(
            "[serial.frame]", "[serial.frame]\ncorrect_single_bit = true", 1
        )
        + "\n[safety]\nmax_frame_errors = 400\n"
    )
    assert "correct_single_bit = true" in rig.read_text()
    plan = tmp_path / "corrupt.toml"
    plan.write_text('[[faults]]\nkind = "card_corruption"\nfraction = 0.01\n')
    res, out, log = run_bench_sim(tmp_path, "--faults", str(plan), rig=rig)
    assert res.exit_code == 0, res.output
    serial = out["rig"]["serial"]
    assert serial["crc_errors"] > 1500 and serial["corrected"] > 1500
    assert serial["frames"] > 10000 and serial["sequence_gaps"] > 100
    assert out["fault"] is None
    gyro = read_run(log)[0]["/hil/tick"]["gyro_dps"]
    assert abs(gyro).max() < 375  # no repaired frame outside the gyro's range was used
    # the default limits stop the same link: 25 % of ticks with errors > 100 per 1000
    res, out, _ = run_bench_sim(
        tmp_path, "--faults", str(plan), rig=_with_frame(tmp_path, "correct_single_bit = true")
    )
    assert res.exit_code == 3 and "serial CRC errors" in res.output


def _with_frame(tmp_path, line):
    rig = tmp_path / "rig-default-limits.toml"
    rig.write_text(BENCH_SIM.read_text().replace("[serial.frame]", f"[serial.frame]\n{line}", 1))
    return rig


def test_bench_sim_reaches_the_safe_state_when_the_card_stops(tmp_path):
    plan = tmp_path / "stop.toml"
    plan.write_text('[[faults]]\nkind = "card_stopped"\nstart_s = 3.0\n')
    res, out, log = run_bench_sim(tmp_path, "--faults", str(plan))
    assert res.exit_code == 3 and "no fresh gyro/encoder frame" in res.output
    ticks = read_run(log)[0]["/hil/tick"]
    t = ticks["t"] - ticks["t"][0]
    stale = (ticks["status"] & int(Status.GYRO_STALE)) != 0
    assert t[stale][0] == pytest.approx(3.0, abs=1.5e-3)
    # the loop stopped at the 5th stale tick (safety.max_stale_ticks = 5), the last one logged
    assert stale.sum() == 5 and t[-1] == pytest.approx(3.004, abs=1.5e-3)
    assert json.loads(read_run(log)[1]["rig"]["outputs_at_stop_v"]) == [0.0, 0.0]


def test_correction_accepts_no_frame_from_random_bytes_and_only_plausible_ones():
    # before the plausibility check: 1 frame "corrected" out of random bytes, and 234 of 71,428
    # bad frames turned into accepted ones with rates up to 21,416 deg/s (the gyro's range: 375)
    rng = np.random.default_rng(7)
    noise = rng.integers(0, 256, 10**6, dtype=np.uint8).tobytes()
    dec = FrameDecoder(FIX)
    got = []
    for i in range(0, len(noise), 4096):
        got += dec.feed(noise[i : i + 4096])
    assert got == [] and dec.corrected == 0
    # frames of a smooth motion, every one but each 10th with 3 flipped bits (beyond what
    # correction is for): whatever is accepted is inside the range and the per-frame steps
    enc = FrameEncoder(FIX)
    dec = FrameDecoder(FIX)
    accepted = []
    for i in range(20000):
        rate = 6.0 * math.cos(2 * math.pi * i * 1e-3)
        b = bytearray(enc.encode(i, (0.0, 0.0, rate), (i, 0)))
        if i % 10:
            for bit in rng.choice(np.arange(16, 28 * 8), 3, replace=False):
                b[bit // 8] ^= 1 << (bit % 8)
        accepted += [(i, f) for f in dec.feed(bytes(b))]
    last = None
    for i, f in accepted:
        assert all(abs(g) <= FIX.max_gyro_dps for g in f.gyro_dps)
        if last is not None and i % 10:  # a repaired frame, checked against the one before
            step = (f.seq - last.seq) & 0xFFFF
            assert 1 <= step <= 16
            assert all(
                abs(a - b) <= FIX.max_gyro_step_dps * step + 1e-9
                for a, b in zip(f.gyro_dps, last.gyro_dps)
            )
        last = f
    wrong = sum(1 for i, f in accepted if i % 10)
    # about 0.7 % of 3-bit damage hits a single-bit syndrome (456 of 64,285 measured); the check
    # rejects most of those (the rest stay within the per-frame steps: 59 of 64,285 measured)
    assert dec.implausible > 40 and wrong < 0.002 * 18000


def test_a_corrected_frame_counts_toward_the_crc_burst_limit():
    import serial as pyserial

    port = pyserial.serial_for_url("loop://", timeout=0)
    card = SerialCard("loop://", 921600, FIX, ser=port)
    enc = FrameEncoder(FIX)
    s = RawSample()
    port.write(enc.encode(0, (0.1, 0.2, 0.3), (10, 20)))
    card.fill(s)
    assert not s.status & Status.FRAME_ERROR
    b = bytearray(enc.encode(1, (0.1, 0.2, 0.3), (11, 20)))
    b[9] ^= 0x04  # one flipped bit: repaired, and still flagged
    port.write(bytes(b))
    s.status = 0
    card.fill(s)
    assert s.encoder_counts.tolist() == [11, 20] and s.status & Status.FRAME_ERROR
    assert card.stats()["corrected"] == 1
    card.close()
