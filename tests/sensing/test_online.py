"""The sensors and the filter advanced block by block (auvtrack.sensing.online) give what
the whole-record functions give: the sensors' ``record`` and ``run_filter``, bit for bit,
however the run is split into blocks."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import pytest

from auvtrack.sensing import eskf as ek
from auvtrack.sensing.load import load_sensor
from auvtrack.sensing.online import OnlineEskf, OnlineSensor, aiding_rows, instants
from tests.sensing.test_eskf import TRANSCEIVER, _short_data

SHIPPED = ["stim300", "workhorse-600", "ms5837-30ba", "hmr3200", "evologics-s2cr-18-34",
           "neo-m8n"]  # fmt: skip
N_COLS = {"imu": 12, "dvl": 10, "pressure": 4, "compass": 1, "usbl": 6, "gnss": 6}


def _truth(kind: str, n: int, rng: np.random.Generator) -> np.ndarray:
    """Random but plausible truth rows: small angles, metres, a depth of 5-40 m."""
    rows = rng.normal(size=(n, N_COLS[kind])) * 0.3
    if kind == "dvl":
        rows[:, 9] = rng.uniform(5.0, 40.0, n)  # depth of O
    if kind in ("usbl", "gnss"):
        rows[:, 3:6] *= 100.0
        rows[:, 5] = np.abs(rows[:, 5]) * (1.0 if kind == "usbl" else -0.01)
    if kind == "pressure":
        rows[:, 3] = rng.uniform(1.0, 40.0, n)
    return rows


def _splits(n: int, rng: np.random.Generator) -> list[int]:
    cuts = np.sort(rng.choice(np.arange(1, n), size=min(n - 1, 7), replace=False))
    return [0, *cuts.tolist(), n]


@pytest.mark.parametrize("name", SHIPPED)
def test_blocks_give_the_record_bit_for_bit(name: str) -> None:
    """OnlineSensor over random blocks == the sensor's record over the whole truth: every
    field, NaN where invalid, the IMU's bias state included."""
    rng = np.random.default_rng(11)
    sensor = load_sensor(name)
    kind = sensor.spec.kind
    n = 57
    truth = np.ascontiguousarray(_truth(kind, n, rng))
    seabed, tr = 60.0, np.array([3.0, -2.0, 0.0])
    onl = OnlineSensor(sensor, seed=5, t0=2.0, seabed_depth=seabed, transceiver_n=tr)
    cuts = _splits(n, rng)
    for a, b in itertools.pairwise(cuts):
        onl.sample(np.ascontiguousarray(truth[a:b]))
    got = onl.record()
    if kind == "dvl":
        ref = sensor.record(truth, seabed, seed=5, t0=2.0)
    elif kind == "usbl":
        ref = sensor.record(truth, seed=5, transceiver_n=tr, t0=2.0)
    elif kind == "compass":
        ref = sensor.record(truth[:, 0], seed=5, t0=2.0)
    else:
        ref = sensor.record(truth, seed=5, t0=2.0)
    for field in ref.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(got, field), getattr(ref, field), err_msg=field)


def test_a_different_seed_or_name_changes_the_noise() -> None:
    """The premise of the test above: the readings depend on the stream (else equality
    would say nothing)."""
    rng = np.random.default_rng(1)
    sensor = load_sensor("stim300")
    truth = np.ascontiguousarray(_truth("imu", 20, rng))
    a = OnlineSensor(sensor, seed=5, t0=0.0)
    b = OnlineSensor(sensor, seed=6, t0=0.0)
    assert not np.array_equal(a.sample(truth)["f_s"], b.sample(truth)["f_s"])


def test_instants_are_those_record_stamps() -> None:
    s = load_sensor("hmr3200")
    t = instants(s, 1.0, 3.0)
    np.testing.assert_array_equal(t, 1.0 + np.arange(t.shape[0]) * s.params[0])
    assert t[-1] <= 3.0 + 1e-9 and t[-1] + s.params[0] > 3.0


def _online_filter(eskf: ek.Eskf, data: Any, x0: np.ndarray, blocks: list[int]) -> OnlineEskf:
    """OnlineEskf fed as the closed loop feeds it: at each block end, the aiding readings
    stamped up to then, then the IMU steps of the block."""
    imu = np.hstack([data.imu.f_s, data.imu.omega_s])
    t_imu = data.imu.t
    n = t_imu.shape[0]
    capacity = sum(len(r.t) for r in data.records.values())
    f = OnlineEskf(eskf, x0, eskf.initial_covariance(), float(t_imu[0]), n,
                   max(np.diff(blocks)), capacity)  # fmt: skip
    taken = dict.fromkeys(data.records, 0)
    kind_of = {"dvl": "dvl", "depth": "pressure", "heading": "compass", "usbl": "usbl"}
    for a, b in itertools.pairwise(blocks):
        t_end = t_imu[b - 1]
        for kind, rec in data.records.items():
            i0 = taken[kind]
            i1 = int(np.searchsorted(rec.t, t_end + 1e-9, side="right"))
            if i1 > i0:
                block = {k: getattr(rec, k)[i0:i1] for k in rec.__dataclass_fields__
                         if np.ndim(getattr(rec, k)) > 0}  # fmt: skip
                z, valid = aiding_rows(kind_of[kind], _fields(kind, block))
                aux = np.broadcast_to(TRANSCEIVER, (i1 - i0, 3)).copy() if kind == "usbl" else None
                f.add(kind, rec.t[i0:i1], rec.t_delivered[i0:i1], z, valid, aux)
                taken[kind] = i1
        f.advance(np.ascontiguousarray(imu[a:b]))
    f.finish()
    return f


def _fields(kind: str, block: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    if kind == "depth":
        return {"depth": block["depth"]}
    if kind == "heading":
        return {"heading": block["heading"]}
    return block


@pytest.mark.parametrize("split", ["one", "periods", "random"])
def test_online_filter_equals_run_filter(split: str) -> None:
    """The filter advanced block by block == run_filter over the whole record, bit for bit:
    the estimate and P at every output instant, and every reading's innovation, NIS and
    status, with delayed USBL fixes applied by going back to their stamps across blocks."""
    data, x0, eskf = _short_data(duration=20.0)
    n = data.imu.t.shape[0]
    rng = np.random.default_rng(3)
    if split == "one":
        blocks = [0, n]
    elif split == "periods":  # a 25 Hz controller over the 125 Hz IMU
        blocks = [0, 1, *range(6, n, 5), n]
    else:
        blocks = sorted({0, 1, n, *rng.integers(2, n, 60).tolist()})
    ref = ek.run_filter(eskf, data.imu, x0, dvl=data.records["dvl"],
                        depth=data.records["depth"], heading=data.records["heading"],
                        usbl=data.records["usbl"], transceiver_n=TRANSCEIVER)  # fmt: skip
    got = _online_filter(eskf, data, x0, blocks).output(ref.lever_arm_imu_b)
    np.testing.assert_array_equal(got.t, ref.t)
    np.testing.assert_array_equal(got.x, ref.x)
    np.testing.assert_array_equal(got.P, ref.P)
    for kind, up in ref.updates.items():
        g = got.updates[kind]
        np.testing.assert_array_equal(g.status, up.status, err_msg=kind)
        np.testing.assert_array_equal(g.nis, up.nis, err_msg=kind)
        np.testing.assert_array_equal(g.innovation, up.innovation, err_msg=kind)
    # the premise: there were delayed fixes, applied after their stamp's block
    usbl = ref.updates["usbl"]
    assert np.sum(usbl.status == ek.ACCEPTED) > 10
    assert np.all(usbl.t_delivered > usbl.t + 0.3 - 1e-12)


def test_a_filter_that_forgets_replays_differs() -> None:
    """The premise of the equality: a filter that applies a delayed fix at its delivery
    (no replay from its stamp) differs from run_filter, so equality shows the replay
    across blocks."""
    data, x0, eskf = _short_data(duration=20.0)
    n = data.imu.t.shape[0]
    blocks = [0, 1, *range(6, n, 5), n]
    f = _online_filter(eskf, data, x0, [0, 1])  # warm the kernel; not used
    del f
    rec = data.records["usbl"]
    at_delivery = type(rec)(rec.t_delivered.copy(), rec.t_delivered.copy(), rec.fix_n,
                            rec.valid, rec.outlier, rec.slant_range)  # fmt: skip
    data.records["usbl"] = at_delivery
    got = _online_filter(eskf, data, x0, blocks).output(np.zeros(3))
    data.records["usbl"] = rec
    ref = ek.run_filter(eskf, data.imu, x0, dvl=data.records["dvl"],
                        depth=data.records["depth"], heading=data.records["heading"],
                        usbl=rec, transceiver_n=TRANSCEIVER)  # fmt: skip
    assert np.max(np.abs(got.x[:, 0:3] - ref.x[:, 0:3])) > 1e-4
