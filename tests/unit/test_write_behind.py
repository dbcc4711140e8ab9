"""The write-behind thread of ``apply``: same bytes as writing in one thread, errors from either side
raised in the caller's thread, no thread left behind, memory bounded by the queue."""

from __future__ import annotations

import threading

import pytest

from fluxcal.pipeline import iter_calibrated, iter_l0, open_writer
from fluxcal.pipeline.run import write_behind
from fluxcal.simulate.telemetry import simulate_telemetry, true_calibration, write_l0_cdf


@pytest.fixture(scope="module")
def l0(tmp_path_factory):
    d = tmp_path_factory.mktemp("wb")
    return write_l0_cdf(d / "l0.cdf", simulate_telemetry(5000, seed=3))


META = {"instrument": "selene-lmag", "input": "l0.cdf", "provenance": "", "input_sha256": "",
        "generation_date": "2024-01-01T00:00:00Z"}


def _parts(l0, with_sigma=True):
    return iter_calibrated(iter_l0(l0, 700), [true_calibration().model], with_sigma)


@pytest.mark.parametrize("with_sigma", [True, False])
@pytest.mark.parametrize("owned", [False, True])
def test_same_bytes_as_one_thread(l0, tmp_path, owned, with_sigma):
    """Also with ``owned`` parts (the CDF writer then puts the fill value in place: the flagged rows,
    then the all-NaN sigmas without uncertainty), which must change nothing in the file."""
    flagged = 0
    for suffix in ("cdf", "csv", "nc"):
        a, b = tmp_path / f"a.{suffix}", tmp_path / f"b.{suffix}"
        with open_writer(a, {**META, "output": "x"}) as w:
            for p in _parts(l0, with_sigma):
                w.write(p)
                flagged += int((p["quality"] != 0).sum())
        with open_writer(b, {**META, "output": "x"}) as w:
            seen = sum(len(p["quality"]) for p in write_behind(w, _parts(l0, with_sigma), owned=owned))
        assert seen == 5000
        assert a.read_bytes() == b.read_bytes(), suffix
    assert flagged > 0  # NaN rows were there to fill


class _Failing:
    """A writer whose third write fails like a full disk."""

    def __init__(self) -> None:
        self.written = 0

    def write(self, part):
        if self.written == 2:
            raise OSError(28, "No space left on device")
        self.written += 1


def test_writer_error_reaches_the_caller_and_stops_writing(l0):
    w = _Failing()
    got = 0
    with pytest.raises(OSError, match="No space"):
        for _ in write_behind(w, _parts(l0), depth=1):
            got += 1
    assert w.written == 2  # nothing written after the failure
    assert got < 8  # the producer stopped soon after (5000 records / 700 = 8 parts)
    assert not [t for t in threading.enumerate() if t.name == "fluxcal-write-behind"]


def test_producer_error_stops_the_writer(l0):
    class Counting:
        n = 0

        def write(self, part):
            Counting.n += 1

    def parts():
        for k, p in enumerate(_parts(l0)):
            if k == 3:
                raise KeyboardInterrupt
            yield p

    with pytest.raises(KeyboardInterrupt):
        for _ in write_behind(Counting(), parts()):
            pass
    assert Counting.n == 3  # the parts made before the interrupt are written, then the thread ends
    assert not [t for t in threading.enumerate() if t.name == "fluxcal-write-behind"]


def test_queue_bounds_memory(l0):
    """At most ``depth`` parts wait for the writer: a writer that blocks holds the producer back."""
    gate = threading.Event()
    made = []

    class Slow:
        def write(self, part):
            gate.wait(10)

    def parts():
        for p in _parts(l0):
            made.append(1)
            yield p

    it = write_behind(Slow(), parts(), depth=2)
    consumer = threading.Thread(target=lambda: [None for _ in it])
    consumer.start()
    consumer.join(0.5)
    assert consumer.is_alive()
    assert len(made) <= 2 + 2  # one being written, two queued, one being put
    gate.set()
    consumer.join(10)
    assert len(made) == 8


def test_input_sha256_computed_beside_the_run(l0, tmp_path):
    """The input's SHA-256 (hashed on a thread while the run goes on) is the file's, in CDF and NetCDF."""
    import hashlib

    import cdflib
    import h5netcdf

    from fluxcal.pipeline import apply_file

    want = hashlib.sha256(l0.read_bytes()).hexdigest()
    apply_file(l0, tmp_path / "a.cdf", [true_calibration().model], chunk_size=1000)
    assert cdflib.CDF(str(tmp_path / "a.cdf")).globalattsget()["Input_sha256"] == [want]
    apply_file(l0, tmp_path / "a.nc", [true_calibration().model], chunk_size=1000)
    with h5netcdf.File(tmp_path / "a.nc", "r") as f:
        assert f.attrs["Input_sha256"] == want
