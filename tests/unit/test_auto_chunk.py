"""The automatic chunk size of ``apply``: a file of a few DEFAULT_CHUNKs or fewer is cut into about
AUTO_CHUNKS chunks (the writer's thread then overlaps the reading and calibrating), and the values
written do not depend on it."""

from __future__ import annotations

import cdflib
import numpy as np
import pytest

from fluxcal.pipeline import apply_file, readers
from fluxcal.pipeline.readers import AUTO_CHUNKS, DEFAULT_CHUNK, MIN_AUTO_CHUNK, auto_chunk
from fluxcal.simulate.telemetry import simulate_telemetry, true_calibration, write_l0_cdf


@pytest.mark.parametrize(("records", "want"), [
    (None, DEFAULT_CHUNK), (0, DEFAULT_CHUNK), (1, MIN_AUTO_CHUNK), (1000, MIN_AUTO_CHUNK),
    (4 * MIN_AUTO_CHUNK + 1, MIN_AUTO_CHUNK + 1), (200_000, 50_000), (AUTO_CHUNKS * DEFAULT_CHUNK, DEFAULT_CHUNK),
    (2_000_000, DEFAULT_CHUNK), (10**9, DEFAULT_CHUNK)])
def test_auto_chunk(records, want) -> None:
    assert auto_chunk(records) == want


def test_the_default_chunks_a_mid_size_file_and_writes_the_same_values(tmp_path, monkeypatch) -> None:
    from fluxcal.calibration.selene import load_calibration
    from fluxcal.simulate.telemetry import write_calibration_files

    n = 3 * MIN_AUTO_CHUNK + 123
    l0 = write_l0_cdf(tmp_path / "l0.cdf", simulate_telemetry(n=n, seed=5))
    files = write_calibration_files(tmp_path, true_calibration())
    sets = [load_calibration(files["ground"], files["offsets"], files["alignment"])]
    sizes: list[int] = []
    real = readers.L0Reader.chunks

    def chunks(self, path, chunk_size):
        sizes.append(chunk_size)
        return real(self, path, chunk_size)

    monkeypatch.setattr(readers.L0Reader, "chunks", chunks)
    apply_file(l0, tmp_path / "auto.cdf", sets)
    apply_file(l0, tmp_path / "one.cdf", sets, chunk_size=DEFAULT_CHUNK)
    assert sizes == [auto_chunk(n), DEFAULT_CHUNK] and auto_chunk(n) == MIN_AUTO_CHUNK
    a, b = cdflib.CDF(str(tmp_path / "auto.cdf")), cdflib.CDF(str(tmp_path / "one.cdf"))
    for v in ("Epoch", "B_sensor", "B_sc", "B_sc_sigma", "quality", "range"):
        np.testing.assert_array_equal(a.varget(v), b.varget(v))
