"""The TensorBoard writer: CRC-32C against its published check value, and a read-back."""

from vicjax import tb


def test_crc32c_check_value():
    assert tb.crc32c(b"123456789") == 0xE3069283  # the standard CRC-32C check value


def test_scalars_round_trip(tmp_path):
    w = tb.SummaryWriter(tmp_path)
    w.scalars(10, {"success_rate": 0.5, "episode_reward": -12.25})
    w.scalars(20, {"success_rate": 0.75})
    got = tb.read_scalars(w.path)
    assert got == [
        (10, {"success_rate": 0.5, "episode_reward": -12.25}),
        (20, {"success_rate": 0.75}),
    ]
    raw = bytearray(w.path.read_bytes())
    raw[-6] ^= 0xFF
    w.path.write_bytes(bytes(raw))
    try:
        tb.read_scalars(w.path)
    except ValueError as err:
        assert "corrupt" in str(err)
    else:
        raise AssertionError("a flipped byte must fail the CRC")
