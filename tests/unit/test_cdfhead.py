"""fluxcal.io.cdfhead: a CDF's header parsed once per process, and read again when the file changes."""

from __future__ import annotations

import os

import cdflib
import numpy as np
import pytest

from fluxcal.io import cdfhead


def _cdf(path, source: str) -> None:
    c = cdflib.cdfwrite.CDF(str(path), cdf_spec={"Majority": "Row_major"}, delete=True)
    c.write_globalattrs({"Logical_source": {0: source}})
    c.write_var({"Variable": "x", "Var_Type": "zVariable", "Data_Type": c.CDF_DOUBLE, "Num_Elements": 1,
                 "Rec_Vary": True, "Dim_Sizes": []}, {"FIELDNAM": "x"}, np.arange(4.0))
    c.close()


def test_one_parse_per_file_and_the_same_answers_as_cdflib(tmp_path, monkeypatch) -> None:
    cdfhead.clear()
    p = tmp_path / "a.cdf"
    _cdf(p, "imap_mag_l1a_norm-mago")
    opened = []
    real = cdflib.CDF
    monkeypatch.setattr(cdflib, "CDF", lambda *a, **k: opened.append(a) or real(*a, **k))
    g = cdfhead.global_attrs(p)
    assert g == real(str(p)).globalattsget()
    assert cdfhead.global_attrs(p) is g and list(cdfhead.cdf_info(p).zVariables) == ["x"]
    assert len(opened) == 1  # three questions, one parse


def test_a_rewritten_file_of_the_same_size_is_read_again(tmp_path) -> None:
    cdfhead.clear()
    p = tmp_path / "a.cdf"
    _cdf(p, "imap_mag_l1a_norm-mago")
    st = os.stat(p)
    assert cdfhead.global_attrs(p)["Logical_source"] == ["imap_mag_l1a_norm-mago"]
    _cdf(p, "imap_mag_l1a_norm-magi")  # the same length, the same size
    os.utime(p, ns=(st.st_atime_ns, st.st_mtime_ns))  # and the same modification time
    assert os.stat(p).st_size == st.st_size
    assert cdfhead.global_attrs(p)["Logical_source"] == ["imap_mag_l1a_norm-magi"]


def test_only_the_last_files_are_kept_and_errors_are_not_cached(tmp_path) -> None:
    cdfhead.clear()
    for i in range(cdfhead.KEEP + 3):
        _cdf(tmp_path / f"{i}.cdf", f"src{i}")
        assert cdfhead.global_attrs(tmp_path / f"{i}.cdf")["Logical_source"] == [f"src{i}"]
    assert len(cdfhead._cache) == cdfhead.KEEP
    bad = tmp_path / "bad.cdf"
    with pytest.raises(FileNotFoundError):
        cdfhead.global_attrs(bad)
    _cdf(bad, "now")
    assert cdfhead.global_attrs(bad)["Logical_source"] == ["now"]
