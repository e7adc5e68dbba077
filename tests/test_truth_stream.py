"""The ground-truth stream on zenoh (binary batches of log rows) and the programs' tick counters."""

from __future__ import annotations

import time
from array import array

import numpy as np
import pytest

from quadpath_interfaces.tick_costs import TickCosts
from quadpath_interfaces.truth import (
    COLUMNS,
    STREAM_BATCH_S,
    STREAM_MAGIC,
    decode_truth_batch,
    encode_truth_batch,
    truth_samples,
)
from sitl.truth import TruthRecorder

HIL_PERIOD_S = 0.004


class FakeSession:
    """Stands for a zenoh session: keeps what is put on each key."""

    def __init__(self):
        self.puts: dict[str, list[bytes]] = {}

    def declare_publisher(self, key):
        session = self

        class Publisher:
            def put(self, payload):
                session.puts.setdefault(key, []).append(bytes(payload))

        return Publisher()


def row(i: int) -> tuple[float, ...]:
    return (i * HIL_PERIOD_S, *(float(i * 100 + c) for c in range(1, len(COLUMNS))))


def test_a_batch_round_trips_row_for_row():
    rows = array("d")
    for i in range(3):
        rows.extend(row(i))
    payload = encode_truth_batch(rows)
    assert payload.startswith(STREAM_MAGIC) and len(payload) == 4 + 3 * 8 * len(COLUMNS)
    decoded = decode_truth_batch(payload)
    assert decoded.shape == (3, len(COLUMNS))
    assert np.array_equal(decoded, np.array([row(i) for i in range(3)]))
    samples = truth_samples(payload)
    assert [s["t"] for s in samples] == [0.0, 0.004, 0.008]
    assert samples[1]["position_ned"] == [101.0, 102.0, 103.0] and samples[1]["armed"] is True


@pytest.mark.parametrize("payload", [b"", b"QPT1" + bytes(7), b"{\"t\": 0}", b"XXXX" + bytes(8 * len(COLUMNS))])
def test_what_is_not_a_batch_is_refused(payload):
    with pytest.raises(ValueError, match="not a quadpath truth batch"):
        decode_truth_batch(payload)


def test_the_recorder_sends_every_row_in_batches_of_ten_ms_of_simulated_time(tmp_path):
    session = FakeSession()
    rec = TruthRecorder(tmp_path / "truth.bin", {"run": "test"}, session, vehicle="v1")
    for i in range(100):
        rec.record(row(i))
        rec.publish_pending(i * HIL_PERIOD_S)  # as the simulator calls it, while the autopilot computes
    rec.close()
    batches = session.puts["quadpath/v1/truth"]
    times = [t for b in batches for t in decode_truth_batch(b)[:, 0]]
    assert times == [i * HIL_PERIOD_S for i in range(100)]  # every row, in order, none twice
    spans = [decode_truth_batch(b)[:, 0] for b in batches[:-1]]
    assert all(s[-1] - s[0] >= STREAM_BATCH_S - HIL_PERIOD_S - 1e-9 for s in spans)  # ~10 ms each
    assert len(batches) < 100 / 2  # batched, not one put per row
    assert rec.rows == 100


def test_thinning_publishes_every_nth_row_and_the_log_keeps_them_all(tmp_path):
    session = FakeSession()
    rec = TruthRecorder(tmp_path / "truth.bin", {}, session, vehicle="v", publish_every=5)
    for i in range(50):
        rec.record(row(i))
        rec.publish_pending(i * HIL_PERIOD_S)
    rec.close()
    times = [t for b in session.puts["quadpath/v/truth"] for t in decode_truth_batch(b)[:, 0]]
    assert times == [i * HIL_PERIOD_S for i in range(4, 50, 5)]
    from quadpath_interfaces.truth import TruthLog

    assert len(TruthLog.read(tmp_path / "truth.bin")) == 50


def test_tick_costs_charge_each_stretch_of_time_to_one_activity():
    costs = TickCosts(("work", "wait"))
    t0 = time.perf_counter()
    for _ in range(3):
        time.sleep(0.002)
        costs.mark("wait")
        sum(range(1000))
        costs.mark("work")
        costs.tick()
    elapsed = time.perf_counter() - t0
    s = costs.summary()
    assert s["ticks"] == 3
    assert s["total_s"]["wait"] >= 0.006  # three sleeps of 2 ms
    assert s["wall_s"] == pytest.approx(sum(s["total_s"].values()))
    assert s["wall_s"] <= elapsed + 1e-3  # the marks cover the loop, nothing counted twice
    assert s["us_per_tick"]["wait"] == pytest.approx(s["total_s"]["wait"] / 3 * 1e6)
    costs.restart()
    assert costs.summary()["ticks"] == 0 and costs.summary()["wall_s"] == 0.0
