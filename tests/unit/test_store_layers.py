"""Calibrations layered by kind in the store (issue 13 item 1).

Frames: ``b_sensor`` is the orthogonal sensor-mirror frame (after Cε⁻¹ and the offsets), ``b_sc``
the spacecraft frame (``B_sc = R(α₀+Δα, β₀+Δβ, γ₀+Δγ)ᵀ B_sensor``, eq. 12); nT.  Offsets are
sensor-frame values subtracted after the gain (``u = A M − B_offset``).
"""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from fluxcal.calibration.selene import from_documents
from fluxcal.errors import InputError
from fluxcal.pipeline import calibrate
from fluxcal.profile import load_profile
from fluxcal.store import CalibrationStore
from fluxcal.store.sqlite import SCHEMA_VERSION
from tests.catalogue.harness import run_cli
from tests.strategies_pipeline import fixture_dicts, good_rows, write_fixtures, write_l0_csv_rows

T0 = "2008-01-01T00:00:00Z"
T6 = "2008-01-01T06:00:00Z"
NEW_R0 = {"offset_nT": {"x": 7.25, "y": -3.5, "z": 2.0}, "offset_sigma_nT": {"x": 0.1, "y": 0.2, "z": 0.3}}
SCALAR = {"parameters": {"scale_x": 1.012, "scale_y": 0.991, "scale_z": 1.004, "offset_x_nT": 3.0,
                         "offset_y_nT": -2.0, "offset_z_nT": 1.5, "nonorth_xy_deg": 0.3, "nonorth_xz_deg": -0.2,
                         "nonorth_yz_deg": 0.15},
          "sigma": {"scale_x": 1e-4, "scale_y": 1e-4, "scale_z": 1e-4, "offset_x_nT": 0.2, "offset_y_nT": 0.1,
                    "offset_z_nT": 0.3, "nonorth_xy_deg": 0.01, "nonorth_xz_deg": 0.01, "nonorth_yz_deg": 0.01},
          "condition_number": 3.0, "undetermined": [], "instrument": "selene-lmag"}


def _ns(iso: str) -> int:
    return int(np.datetime64(iso.rstrip("Z"), "ns").astype(np.int64))


def _samples(n: int = 400, seed: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Times from 22:00 the day before to 08:00 (inside and outside the 00:00-06:00 window), every range."""
    rng = np.random.default_rng(seed)
    t = np.sort(rng.integers(_ns("2007-12-31T22:00:00Z"), _ns("2008-01-01T08:00:00Z"), n))
    r = rng.integers(0, 4, n).astype(float)
    digits = rng.integers(-20000, 20000, (n, 3)).astype(float)
    return t, r, digits, np.full(n, 14.7)


def _run(sets, t, r, d, temp):
    ds = calibrate(t, r, d, temp, None, sets)
    return {k: np.asarray(ds[k].values) for k in ("b_sensor", "b_sc", "sigma_sensor", "quality", "set_index")}


@pytest.fixture
def layered(tmp_path):
    """A store: set 1 full (ground + offsets + alignment, open); set 2 offsets of range 0 only, 00:00-06:00."""
    files = write_fixtures(tmp_path)
    off2 = tmp_path / "OFFSETS_SW.json"
    off2.write_text(json.dumps({"instrument": "selene-lmag", "method": "solar wind (Davis-Smith)",
                                "ranges": {"0": NEW_R0}}))
    db = tmp_path / "s.sqlite"
    with CalibrationStore(db) as st:
        st.import_files(files["ground"], files["offsets"], files["alignment"], name="full")
        st.import_files(offsets=off2, valid_from=T0, valid_to=T6, name="sw")
    return {"db": db, "files": files, "off2": off2}


def _merged_set():
    """The hand-merged set: full set with range 0's offsets replaced by the solar-wind ones."""
    d = fixture_dicts()
    d["offsets"]["ranges"]["0"] = NEW_R0
    return from_documents(d["ground"], d["offsets"], d["alignment"], load_profile("selene-lmag"))


def test_offsets_only_set_keeps_alignment_and_other_ranges(layered):
    t, r, d, temp = _samples()
    with CalibrationStore(layered["db"], create=False) as st:
        lay = st.layers("selene-lmag")
    got = _run(lay.calibrations, t, r, d, temp)
    d0 = fixture_dicts()
    full = from_documents(d0["ground"], d0["offsets"], d0["alignment"], load_profile("selene-lmag"))
    ref_full = _run([full], t, r, d, temp)
    ref_merged = _run([_merged_set()], t, r, d, temp)
    inside = (t >= _ns(T0)) & (t < _ns(T6))
    assert inside.any() and (~inside).any()
    for k in ("b_sensor", "b_sc", "sigma_sensor"):
        np.testing.assert_allclose(got[k][inside], ref_merged[k][inside], rtol=0, atol=1e-12)
        np.testing.assert_allclose(got[k][~inside], ref_full[k][~inside], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(got["quality"], ref_full["quality"])
    # the alignment still applies: the spacecraft frame is not the sensor frame, and not the frame of a
    # calibration without the alignment (the bug: the later set alone lost it)
    rel = np.linalg.norm(got["b_sc"] - got["b_sensor"], axis=1) / np.linalg.norm(got["b_sensor"], axis=1)
    assert np.min(rel[inside]) > 1e-5 and np.max(rel[inside]) > 1e-3
    no_al = _run([from_documents(d0["ground"], d0["offsets"], None, load_profile("selene-lmag"))],
                 t, r, d, temp)
    rel = np.linalg.norm(got["b_sc"] - no_al["b_sc"], axis=1) / np.linalg.norm(got["b_sensor"], axis=1)
    assert np.min(rel[inside]) > 1e-6 and np.max(rel[inside]) > 1e-3
    # range 0 inside the window takes the new offsets (others unchanged): B_sensor moves by -Cε⁻¹ ΔO
    r0 = inside & (r == 0)
    delta = np.array([7.25, -3.5, 2.0]) - np.array([d0["offsets"]["ranges"]["0"]["offset_nT"][a] for a in "xyz"])
    shift = -(full.sensor().ranges[0].matrix @ delta)   # Mx = Cε⁻¹
    np.testing.assert_allclose(got["b_sensor"][r0] - ref_full["b_sensor"][r0], np.broadcast_to(shift, (r0.sum(), 3)),
                               atol=1e-9)
    others = inside & (r != 0)
    np.testing.assert_allclose(got["b_sc"][others], ref_full["b_sc"][others], atol=1e-12)
    assert [s.describe().split(": ", 1)[1] for s in lay.segments] == [
        "ground #1; offsets ranges 0,1,2,3 #1; alignment #1",
        "ground #1; offsets ranges 1,2,3 #1, range 0 #2; alignment #1",
        "ground #1; offsets ranges 0,1,2,3 #1; alignment #1"]
    # an offsets-only set is an intended update: a note, not a warning (issue 21 item 5)
    assert lay.warnings == []
    assert len(lay.notes) == 1 and "store set 2 (sw v1) updates the offsets of range 0 of set 1 (full v1)" in \
        lay.notes[0] and "2008-01-01T00:00:00Z, 2008-01-01T06:00:00Z" in lay.notes[0]


def test_apply_store_names_both_sets_and_warns(layered, tmp_path):
    """The CLI: same numbers as the hand-merged files, the L1 names both sets, the terminal warns."""
    import xarray as xr

    rows = []
    for k in range(4):
        rows += good_rows(40, range_index=k, start_s=10 * k)
    l0 = write_l0_csv_rows(tmp_path / "l0.csv", rows)  # all inside 00:00-06:00
    d = fixture_dicts()
    d["offsets"]["ranges"]["0"] = NEW_R0
    merged = tmp_path / "OFFSETS_merged.json"
    merged.write_text(json.dumps(d["offsets"]))
    f = layered["files"]
    r1 = run_cli(["apply", l0, "--store", layered["db"], "--out", tmp_path / "a.csv"])
    r2 = run_cli(["apply", l0, "--ground", f["ground"], "--offsets", merged, "--alignment", f["alignment"],
                  "--out", tmp_path / "b.csv"])
    assert r1.code == 0 and r2.code == 0, (r1.stderr, r2.stderr)
    a = np.genfromtxt(tmp_path / "a.csv", delimiter=",", names=True)
    b = np.genfromtxt(tmp_path / "b.csv", delimiter=",", names=True)
    for name in ("bx_sensor", "by_sensor", "bz_sensor", "bx_sc", "by_sc", "bz_sc"):
        np.testing.assert_allclose(a[name], b[name], rtol=0, atol=1e-12)
    bs = np.stack([a[f"b{c}_sensor"] for c in "xyz"], axis=1)
    bo = np.stack([a[f"b{c}_sc"] for c in "xyz"], axis=1)
    assert np.all(np.linalg.norm(bo - bs, axis=1) > 1e-4 * np.linalg.norm(bs, axis=1))  # the alignment applies
    assert "fluxcal: note: store set 2 (sw v1) updates the offsets of range 0 of set 1 (full v1)" in r1.stderr
    assert "fluxcal: warning:" not in r1.stderr
    assert "offsets #1 (full v1), #2 (sw v1)" in r1.stderr
    r3 = run_cli(["apply", l0, "--store", layered["db"], "--out", tmp_path / "a.nc"])
    assert r3.code == 0, r3.stderr
    with xr.open_dataset(tmp_path / "a.nc", engine="h5netcdf") as ds:
        att = dict(ds.attrs)
        idx = np.unique(ds["calibration_set"].values)
    assert att["Calibration_set_offsets"] == "1 (full v1), 2 (sw v1)"
    assert att["Calibration_set_ground"] == "1 (full v1)" and att["Calibration_set_alignment"] == "1 (full v1)"
    assert "range 0 #2" in att["Calibration_segments"] and att["Calibration_warnings"] == "none"
    assert "updates the offsets of range 0" in att["Calibration_notes"]
    assert idx.tolist() == [1]  # every sample in segment 1 of Calibration_segments
    assert "sw v1" in att["Calibration_provenance"] or "#2/offsets" in att["Calibration_provenance"]


def test_offsets_fallback_warned_and_recorded(tmp_path):
    """A range missing from every offsets set: profile defaults, a terminal warning, an L1 attribute
    (for --store and for plain files alike)."""
    import xarray as xr

    files = write_fixtures(tmp_path)
    o = json.loads(files["offsets"].read_text())
    o["ranges"] = {"0": o["ranges"]["0"], "2": o["ranges"]["2"]}
    part = tmp_path / "OFFSETS_part.json"
    part.write_text(json.dumps(o))
    l0 = write_l0_csv_rows(tmp_path / "l0.csv", good_rows(30, range_index=1))
    r = run_cli(["apply", l0, "--ground", files["ground"], "--offsets", part, "--out", tmp_path / "p.nc"])
    assert r.code == 0, r.stderr
    assert "fluxcal: warning:" in r.stderr and "1, 3" in r.stderr
    with xr.open_dataset(tmp_path / "p.nc", engine="h5netcdf") as ds:
        assert ds.attrs["Calibration_offset_fallback_ranges"] == "1, 3"
    db = tmp_path / "s.sqlite"
    assert run_cli(["store", "import", "--db", db, "--ground", files["ground"], "--offsets", part]).code == 0
    r = run_cli(["apply", l0, "--store", db, "--out", tmp_path / "s.nc"])
    assert r.code == 0, r.stderr
    assert "no stored set holds offsets of ranges 1,3" in r.stderr
    with xr.open_dataset(tmp_path / "s.nc", engine="h5netcdf") as ds:
        assert ds.attrs["Calibration_offset_fallback_ranges"] == "1, 3"
    # without fallback the attribute is absent from a plain-files run
    r = run_cli(["apply", l0, "--ground", files["ground"], "--offsets", files["offsets"], "--out", tmp_path / "f.nc"])
    assert r.code == 0 and "warning" not in r.stderr
    with xr.open_dataset(tmp_path / "f.nc", engine="h5netcdf") as ds:
        assert "Calibration_offset_fallback_ranges" not in ds.attrs


def test_scalar_calibration_import_and_apply(tmp_path):
    """SCALAR.json corrects the sensor-frame field, B' = C(ε) S (B − O), checked against
    fluxcal.natural.scalar.apply_scalar_calibration on the run without it; the rotation to the
    spacecraft frame is applied after it (the same matrix as without the scalar calibration)."""
    from fluxcal.natural.scalar import PARAMETER_NAMES, apply_scalar_calibration

    files = write_fixtures(tmp_path)
    sc = tmp_path / "SCALAR.json"
    sc.write_text(json.dumps(SCALAR))
    db = tmp_path / "s.sqlite"
    r = run_cli(["store", "import", "--db", db, "--ground", files["ground"], "--offsets", files["offsets"],
                 "--alignment", files["alignment"], "--name", "full"])
    assert r.code == 0, r.stderr
    r = run_cli(["store", "import", "--db", db, "--scalar", sc, "--name", "scalar"])
    assert r.code == 0, r.stderr
    assert json.loads(r.stdout)["sha256"].keys() == {"scalar"}
    t, rr, d, temp = _samples(300, seed=5)
    with CalibrationStore(db, create=False) as st:
        lay = st.layers("selene-lmag")
        plain = st.calibration_set(1)
    assert len(lay.segments) == 1 and lay.segments[0].scalar == 2 and lay.segments[0].ground == 1
    got = _run(lay.calibrations, t, rr, d, temp)
    ref = _run([plain], t, rr, d, temp)
    p = [SCALAR["parameters"][k] for k in PARAMETER_NAMES]
    np.testing.assert_allclose(got["b_sensor"], apply_scalar_calibration(p, ref["b_sensor"]), rtol=0, atol=1e-8)
    # ref: b_sc = Q b_sensor with one rotation Q (constant alignment); recover Q by least squares
    q = np.linalg.lstsq(ref["b_sensor"], ref["b_sc"], rcond=None)[0].T
    np.testing.assert_allclose(q @ q.T, np.eye(3), atol=1e-9)
    np.testing.assert_allclose(got["b_sc"], got["b_sensor"] @ q.T, rtol=0, atol=1e-7)
    assert np.all(np.isfinite(got["sigma_sensor"])) and np.all(got["sigma_sensor"] > ref["sigma_sensor"] * 0.5)
    r = run_cli(["store", "show", "2", "--db", db])
    shown = json.loads(r.stdout)
    assert shown["kinds"] == ["scalar"] and shown["numbers"]["scalar"]["parameters"]["scale_x"] == 1.012
    assert any("scale_x 1.012" in ln for ln in shown["values"]["scalar"])


def test_scalar_composition_matches_model_math():
    """apply_scalar_to_calibration: K Mx u + K(oa - O) against the model's numpy reference, per range."""
    from fluxcal.natural.scalar import PARAMETER_NAMES, apply_scalar_calibration
    from fluxcal.store.layers import apply_scalar_to_calibration

    d = fixture_dicts()
    cal = from_documents(d["ground"], d["offsets"], d["alignment"], load_profile("selene-lmag"))
    p = [SCALAR["parameters"][k] for k in PARAMETER_NAMES]
    cal2 = apply_scalar_to_calibration(cal, p, [SCALAR["sigma"][k] for k in PARAMETER_NAMES])
    rng = np.random.default_rng(11)
    c = rng.integers(-30000, 30000, (50, 3)).astype(float)
    r = rng.integers(0, 4, 50)
    a = cal.apply(c, r, temperature_C=np.full(50, 20.0))
    b = cal2.apply(c, r, temperature_C=np.full(50, 20.0))
    np.testing.assert_allclose(b["b_sensor"], apply_scalar_calibration(p, a["b_sensor"]), atol=1e-8)
    # the scalar offsets' sigmas enter the sensor-frame sigma
    assert np.all(b["sigma_sensor"] ** 2 > a["sigma_sensor"] ** 2 * 0.9)


def test_general_calibration_set(tmp_path):
    """A CAL.json set applies whole; a later full set hides it; an offsets-only set on top is refused."""
    files = write_fixtures(tmp_path)
    d = fixture_dicts()
    cs = cal = from_documents(d["ground"], d["offsets"], d["alignment"], load_profile("selene-lmag"))
    calf = tmp_path / "CAL.json"
    cal.to_json(calf)
    db = tmp_path / "s.sqlite"
    r = run_cli(["store", "import", "--db", db, "--calibration", calf, "--name", "general"])
    assert r.code == 0, r.stderr
    t, rr, dig, temp = _samples(200, seed=9)
    with CalibrationStore(db, create=False) as st:
        lay = st.layers("selene-lmag")
        show = run_cli(["store", "show", "1", "--db", db])
    assert lay.segments[0].calibration == 1
    got = _run(lay.calibrations, t, rr, dig, temp)
    ref = _run([cs], t, rr, dig, temp)
    for k in ("b_sensor", "b_sc"):
        np.testing.assert_allclose(got[k], ref[k], rtol=0, atol=1e-9)
    shown = json.loads(show.stdout)
    assert shown["kinds"] == ["calibration"]
    m = shown["numbers"]["calibration"]["sensors"]
    assert next(iter(m.values()))["ranges"]["0"]["gain"] == pytest.approx(cs.sensor().ranges[0].gain.tolist())
    # an offsets-only set on top of a general calibration cannot be merged into it: refused, never silent
    off2 = tmp_path / "O2.json"
    off2.write_text(json.dumps({"instrument": "selene-lmag", "ranges": {"0": NEW_R0}}))
    assert run_cli(["store", "import", "--db", db, "--offsets", off2, "--valid-from", T0, "--valid-to", T6]).code == 0
    l0 = write_l0_csv_rows(tmp_path / "l0.csv", good_rows(20))
    r = run_cli(["apply", l0, "--store", db, "--out", tmp_path / "x.csv"])
    assert r.code == 2 and "general calibration" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.csv").exists()
    # a later full set replaces it (warned)
    assert run_cli(["store", "import", "--db", db, "--ground", files["ground"], "--offsets", files["offsets"],
                    "--valid-from", "2008-01-01T06:00:00Z"]).code == 0
    with CalibrationStore(db, create=False) as st:
        lay = st.layers("selene-lmag", _ns("2008-01-01T07:00:00Z"))
    assert any("hides the general calibration of set 1" in w for w in lay.warnings)


def test_store_show_prints_values(layered):
    r = run_cli(["store", "show", "1", "--db", layered["db"]])
    assert r.code == 0, r.stderr
    doc = json.loads(r.stdout)
    d = fixture_dicts()
    assert doc["kinds"] == ["ground", "offsets", "alignment"]
    g0 = d["ground"]["ranges"]["0"]
    sens = g0.get("sensitivity_at_average_angles_nT_per_digit") or g0["sensitivity_nT_per_digit"]
    assert doc["numbers"]["ground"]["ranges"]["0"]["sensitivity_nT_per_digit"] == [sens[a] for a in "xyz"]
    assert doc["numbers"]["ground"]["sensor_angles_deg"] == d["ground"]["average"]["sensor_angles_deg"]
    off = d["offsets"]["ranges"]["3"]["offset_nT"]
    assert doc["numbers"]["offsets"]["ranges"]["3"]["offset_nT"] == [off[a] for a in "xyz"]
    assert doc["numbers"]["alignment"]["alpha_deg"] == d["alignment"]["alpha_deg"]
    assert any("range 0: sensitivity" in ln for ln in doc["values"]["ground"])
    assert any("alignment deviation" in ln for ln in doc["values"]["alignment"])
    r = run_cli(["store", "show", "2", "--db", layered["db"]])
    doc = json.loads(r.stdout)
    assert doc["kinds"] == ["offsets"] and doc["valid_from"] == T0 and doc["valid_to"] == T6
    assert doc["numbers"]["offsets"]["ranges"]["0"]["offset_nT"] == [7.25, -3.5, 2.0]


def test_import_needs_some_kind_and_refuses_empty_and_pipes(tmp_path):
    db = tmp_path / "s.sqlite"
    with CalibrationStore(db) as st:
        with pytest.raises(InputError, match="at least one of"):
            st.import_files()
        empty = tmp_path / "empty.json"
        empty.write_text("")
        with pytest.raises(InputError, match=r"empty\.json.*an empty file"):
            st.import_files(offsets=empty, instrument="selene-lmag")
        fifo = tmp_path / "fifo"
        import os

        os.mkfifo(fifo)
        with pytest.raises(InputError, match="regular file"):
            st.import_files(offsets=fifo, instrument="selene-lmag")
        assert st.list() == []


def test_version_1_store_read_and_upgraded(tmp_path, layered):
    """A store of schema 1 (kinds ground/offsets/alignment only) is read as it is and upgraded by an import."""
    db = tmp_path / "v1.sqlite"
    con = sqlite3.connect(db)
    src = sqlite3.connect(layered["db"])
    schema = [r[0] for r in src.execute("SELECT sql FROM sqlite_master WHERE sql IS NOT NULL "
                                        "AND name NOT LIKE 'sqlite_%'")]
    for stmt in schema:
        con.execute(stmt.replace(", 'scalar', 'calibration', 'spin'", "").replace("'scalar', 'calibration'", "")
                    .replace("'alignment', )", "'alignment')"))
    for table in ("calibration_set", "document"):
        rows = src.execute(f"SELECT * FROM {table} WHERE {'id' if table == 'calibration_set' else 'set_id'} = 1")
        for row in rows:
            con.execute(f"INSERT INTO {table} VALUES ({','.join('?' * len(row))})", row)
    con.execute("PRAGMA user_version = 1")
    con.commit()
    with pytest.raises(sqlite3.IntegrityError):  # the old CHECK refuses the new kinds
        con.execute("INSERT INTO document VALUES (1, 'scalar', '{}', NULL, 'x')")
    con.close()
    src.close()
    sc = tmp_path / "SCALAR.json"
    sc.write_text(json.dumps(SCALAR))
    with CalibrationStore(db, create=False) as st:
        assert [s.id for s in st.list()] == [1]
        st.import_files(scalar=sc)
        assert [sorted(s.sha256) for s in st.list()] == [["alignment", "ground", "offsets"], ["scalar"]]
    con = sqlite3.connect(db)
    assert con.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
    assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    con.close()


def test_export_is_all_or_nothing(layered, tmp_path):
    out = tmp_path / "exp"
    out.mkdir()
    (out / "ALIGNMENT.json").mkdir()  # the third file cannot be published
    with CalibrationStore(layered["db"], create=False) as st:
        with pytest.raises(InputError):
            st.export(1, out)
    assert sorted(p.name for p in out.iterdir()) == ["ALIGNMENT.json"]
    out2 = tmp_path / "exp2"
    out2.mkdir()
    with CalibrationStore(layered["db"], create=False) as st:
        got = st.export(2, out2)
    assert list(got) == ["offsets"] and (out2 / "OFFSETS.json").read_bytes() == layered["off2"].read_bytes()


def test_damaged_store_is_one_line_error(tmp_path, layered):
    data = bytearray(Path(layered["db"]).read_bytes())
    bad = tmp_path / "bad.sqlite"
    data[100:4096] = b"\xff" * (4096 - 100)
    bad.write_bytes(bytes(data))
    r = run_cli(["apply", tmp_path / "none.csv", "--store", bad, "--out", tmp_path / "o.csv"])
    assert r.code == 2
    r = run_cli(["store", "list", "--db", bad])
    assert r.code == 2 and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


def _brute(layers, t: int, kind: str, r: int | None = None):
    held = [L.id for L in layers if L.valid_from_ns <= t < L.valid_to_ns and (
        r in L.offset_ranges() if kind == "offsets" else kind in L.docs)]
    return max(held) if held else None


def test_layering_matches_brute_force_choice():
    """Property (seeded, Hypothesis): at any time the segment's choice of each kind (offsets per range) is the
    newest set valid then that holds it — computed here by brute force over the sets."""
    from hypothesis import given, settings
    from hypothesis import strategies as st

    from fluxcal.store.layers import Layer, build_layers

    d = fixture_dicts()
    prof = load_profile("selene-lmag")
    hours = [_ns("2008-01-01T00:00:00Z") + h * 3_600_000_000_000 for h in range(6)]
    never = (int(np.iinfo(np.int64).min), int(np.iinfo(np.int64).max))

    set_st = st.tuples(st.sampled_from([None, *range(6)]), st.integers(1, 6), st.booleans(), st.booleans(),
                       st.sets(st.integers(0, 3)))

    @settings(max_examples=25, deadline=None, derandomize=True)
    @given(st.lists(set_st, min_size=1, max_size=4))
    def check(specs):
        layers = [Layer(1, "base v1", never[0], never[1], {"ground": d["ground"], "offsets": d["offsets"]})]
        for i, (lo, width, ground, align, ranges) in enumerate(specs, start=2):
            docs = {}
            if ground:
                docs["ground"] = d["ground"]
            if align:
                docs["alignment"] = d["alignment"]
            if ranges:
                docs["offsets"] = {"ranges": {str(r): d["offsets"]["ranges"][str(r)] for r in ranges}}
            if not docs:
                docs["alignment"] = d["alignment"]
            vf = never[0] if lo is None else hours[lo]
            vt = never[1] if lo is None else hours[lo] + width * 1_800_000_000_000
            layers.append(Layer(i, f"s v{i}", vf, vt, docs))
        lay = build_layers(layers, prof)
        probes = sorted({h + k for h in hours for k in (-1, 0, 1)} | {h + 900_000_000_000 for h in hours})
        for t in probes:
            seg = [s for s in lay.segments if s.valid_from_ns <= t < s.valid_to_ns]
            assert len(seg) == 1
            s = seg[0]
            assert s.ground == _brute(layers, t, "ground")
            assert s.alignment == _brute(layers, t, "alignment")
            assert dict(s.offsets) == {r: _brute(layers, t, "offsets", r) for r in range(4)}
        for a, b in zip(lay.segments[:-1], lay.segments[1:], strict=True):  # joined where the choice is equal
            assert a.valid_to_ns <= b.valid_from_ns and (a.valid_to_ns < b.valid_from_ns or a.key != b.key)
        assert len(lay.calibrations) == len(lay.segments)

    check()


def test_imap_calibration_cdf_is_stored_as_cal_json(tmp_path):
    """IMAP MAG's L1B calibration CDF is imported as a general calibration (converted to CAL.json, same model)."""
    from fluxcal.calibration.imap import builtin_calibration_path, from_imap_cdf

    db = tmp_path / "s.sqlite"
    cdf = builtin_calibration_path()
    r = run_cli(["store", "import", "--db", db, "--calibration", cdf])
    assert r.code == 0, r.stderr
    assert json.loads(r.stdout)["method"] == "general calibration (IMAP MAG L1B calibration CDF)"
    ref = from_imap_cdf(cdf)
    with CalibrationStore(db, create=False) as st:
        got = st.layer(1).docs["calibration"]
        exp = st.export(1, tmp_path)
    assert list(exp) == ["calibration"] and exp["calibration"].name == "CAL.json"
    for name, sc in ref.sensors.items():
        for rr, rc in sc.ranges.items():
            np.testing.assert_array_equal(got.sensors[name].ranges[rr].matrix, rc.matrix)
        assert got.sensors[name].time_shift_ns == sc.time_shift_ns
