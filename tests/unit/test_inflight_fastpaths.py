"""The fast paths of ``inflight fit`` give exactly what the plain ones give.

- :func:`fluxcal.io.jsontext.dumps_indented` is ``json.dumps(_jsonable(x), indent=2) + "\\n"`` byte for byte;
- :meth:`AlignmentDocument.from_fit` (no deep copy, the series parsed in one pass) equals ``from_dict`` with the
  entry-by-entry checks, and every refusal of those checks is unchanged;
- :func:`read_event_columns` (label runs, one (N, 3) field array) builds the same :class:`EventSet` as the
  object arrays of :func:`read_events`, sorted or not, and refuses the same inputs with the same message;
- the CLI summary made from the document in memory is the summary of the file it wrote.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fluxcal.calibration import documents as docs
from fluxcal.calibration.documents import AlignmentDocument
from fluxcal.calibration.documents import alignment as alignment_doc
from fluxcal.cli._summary import summarize_file
from fluxcal.errors import InputError
from fluxcal.inflight import alignment_document, fit_events
from fluxcal.inflight import events as ev
from fluxcal.inflight.api import events_from_columns
from fluxcal.io.atomic import _jsonable
from fluxcal.io.jsontext import dumps_indented
from fluxcal.simulate.samc import simulate_samc
from tests.catalogue.harness import run_cli


def _reference_json(x: object) -> str:
    return json.dumps(_jsonable(x), indent=2) + "\n"


# --------------------------------------------------------------------------- dumps_indented
CASES = [{}, [], (), 0, -7, 10**40, 1.5, -0.0, 1e-5, 1e16, 1e300, float("nan"), float("inf"), "s", "é\"\\\n\t\x00",
         None, True, False, [[[]]], {"a": []}, {"a": {}}, [1.0, float("nan")], [1.5, 2.0], (1, "x", None),
         {"x": np.float32(1.1), "y": np.int64(3), "z": np.bool_(True), "w": np.array([[1.0, np.inf], [2, 3]]),
          "v": np.array(2.5), "u": np.float64(np.nan), 1: "int key", None: "none key", 2.5: "float key", False: 1},
         {"a": [{"b": [1e300, -0.0, 1e16], "c": {"d": None}}], "e": "ü"}]


@pytest.mark.parametrize("value", CASES, ids=range(len(CASES)))
def test_dumps_indented_is_json_dumps_of_jsonable(value: object) -> None:
    assert dumps_indented(value) == _reference_json(value)


_leaf = (st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8)
         | st.floats(width=32).map(np.float32) | st.integers(-1000, 1000).map(np.int64) | st.booleans().map(np.bool_))
_tree = st.recursive(_leaf, lambda kids: st.lists(kids, max_size=4) | st.tuples(kids, kids)
                     | st.dictionaries(st.text(max_size=5) | st.integers(), kids, max_size=4), max_leaves=30)


@settings(max_examples=300, deadline=None)
@given(_tree)
def test_dumps_indented_property(value: object) -> None:
    assert dumps_indented(value) == _reference_json(value)


def test_dumps_indented_refuses_what_json_refuses() -> None:
    for bad in ({"a": object()}, [{1, 2}], {"a": b"bytes"}):
        with pytest.raises(TypeError):
            _reference_json(bad)
        with pytest.raises(TypeError):
            dumps_indented(bad)


# --------------------------------------------------------------------------- the document
@pytest.fixture(scope="module")
def fitted(tmp_path_factory) -> tuple:
    d = tmp_path_factory.mktemp("fast")
    sim = simulate_samc(n_events=6, seed=17)
    sim.write_csv(d / "EVENTS.csv")
    return d, fit_events(d / "EVENTS.csv")


def _same_document(a: AlignmentDocument, b: AlignmentDocument) -> None:
    assert a.raw == b.raw or json.dumps(_jsonable(a.raw)) == json.dumps(_jsonable(b.raw))
    np.testing.assert_array_equal(a.deviation_deg, b.deviation_deg)
    np.testing.assert_array_equal(a.sigma_deg, b.sigma_deg)
    assert (a.position_deviation_m, a.chi2_reduced, a.instrument, a.source) == (
        b.position_deviation_m, b.chi2_reduced, b.instrument, b.source)
    assert (a.series is None) == (b.series is None)
    for x, y in zip(a.series or (), b.series or (), strict=True):
        assert (x.event, x.time_ns, x.valid_from_ns, x.valid_to_ns) == (y.event, y.time_ns, y.valid_from_ns,
                                                                          y.valid_to_ns)
        np.testing.assert_array_equal(x.deviation_deg, y.deviation_deg)
        np.testing.assert_array_equal(x.sigma_deg, y.sigma_deg)
        assert x.deviation_deg.dtype == y.deviation_deg.dtype and not x.deviation_deg.flags.writeable
        assert not x.sigma_deg.flags.writeable


def _slow(monkeypatch) -> None:
    monkeypatch.setattr(alignment_doc, "_series_fast", lambda series: None)


def test_from_fit_is_from_dict_and_writes_the_same_bytes(fitted, monkeypatch) -> None:
    d, fit = fitted
    fast = AlignmentDocument.from_fit(fit, "selene-lmag", "v", source="A.json")
    plain = alignment_document(fit, "selene-lmag", "v")
    assert fast.raw is not plain
    with monkeypatch.context() as m:
        _slow(m)
        ref = AlignmentDocument.from_dict(plain, "A.json")
    _same_document(fast, ref)
    # the bytes of the shared serialiser (the base class's to_json)
    assert fast.to_json(d / "A.json") == docs._Document.to_json(ref)
    assert (d / "A.json").read_text() == _reference_json(plain)
    _same_document(AlignmentDocument.from_json(d / "A.json"), AlignmentDocument.from_dict(plain, str(d / "A.json")))


def _edited(doc: dict, i: int, key: str, value: object, sub: str | None = None) -> dict:
    out = json.loads(json.dumps(_jsonable(doc)))
    tab = out["series"][i] if sub is None else out["series"][i][sub]
    if value is _DROP:
        tab.pop(key, None)
    else:
        tab[key] = value
    return out


_DROP = object()
EDITS = [("alpha_deg", 0), ("alpha_deg", 3), ("beta_deg", float("nan")), ("gamma_deg", 11.0), ("gamma_deg", -10.0),
         ("alpha_deg", "0.1"), ("alpha_deg", None), ("alpha_deg", True), ("beta_deg", _DROP), ("time", 5),
         ("time", "yesterday"), ("time", "3000-01-01T00:00:00Z"), ("time", "+2008-01-01T00:00:00Z"),
         ("time", "NaT"), ("time", " 2008-01-01T00:00:00.500+00:00 "), ("time", None), ("valid_from", "2008-13-01"),
         ("valid_to", []), ("event", None), ("event", 3.5), ("sigma", None), ("sigma", [1, 2]),
         ("sigma", {"alpha_deg": -0.5})]
SIGMA_EDITS = [("alpha_deg", 0), ("beta_deg", float("inf")), ("gamma_deg", "x"), ("alpha_deg", -1e-3),
               ("alpha_deg", _DROP)]


@pytest.mark.parametrize(("key", "value", "sub"), [(k, v, None) for k, v in EDITS]
                         + [(k, v, "sigma") for k, v in SIGMA_EDITS])
def test_series_parsed_in_one_pass_or_refused_as_before(fitted, monkeypatch, key, value, sub) -> None:
    """Each edit of one series entry: the document, or the message, of the entry-by-entry checks."""
    _, fit = fitted
    doc = _edited(alignment_document(fit, "selene-lmag", "v"), 2, key, value, sub)
    with monkeypatch.context() as m:
        _slow(m)
        try:
            ref = AlignmentDocument.from_dict(doc, "A.json")
        except InputError as exc:
            with pytest.raises(InputError) as got:
                AlignmentDocument.from_dict(doc, "A.json")
            assert str(got.value) == str(exc)
            return
    _same_document(AlignmentDocument.from_dict(doc, "A.json"), ref)


# --------------------------------------------------------------------------- the events
def _write(cols: dict, path: Path, order: np.ndarray | None = None, event_text=None) -> Path:
    idx = np.arange(len(cols["time_s"])) if order is None else order
    ev_txt = cols["event"].astype(str) if event_text is None else event_text
    lines = ["event,coil,time_s,current_A,bx,by,bz,utc"]
    utc = np.datetime_as_string(cols["utc"], unit="ms")
    for i in idx:
        lines.append(f"{ev_txt[i]},{cols['coil'][i]},{cols['time_s'][i]:.5f},{cols['current_A'][i]:.6f},"
                     f"{cols['bx'][i]:.4f},{cols['by'][i]:.4f},{cols['bz'][i]:.4f},{utc[i]}Z")
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def sim_columns() -> dict:
    return simulate_samc(n_events=5, seed=23).columns


def _same_events(a: ev.EventSet, b: ev.EventSet) -> None:
    assert a.labels == b.labels and a.coils == b.coils and a.source == b.source
    for k in ("s", "cov", "present", "time_s", "utc", "run_event", "run_coil"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    for k in ("s", "cov", "noise_cov", "residual_rms", "information", "n", "dof", "background", "max_current_A"):
        np.testing.assert_array_equal(getattr(a.signals, k), getattr(b.signals, k), err_msg=k)


def _layouts(cols: dict) -> dict[str, tuple]:
    n = len(cols["time_s"])
    runs = np.flatnonzero(np.r_[True, (cols["event"][1:] != cols["event"][:-1])
                                | (cols["coil"][1:] != cols["coil"][:-1])])
    bounds = np.r_[runs, n]
    pieces = [np.arange(bounds[j], bounds[j + 1]) for j in range(len(runs))]
    labels = cols["event"].astype(str).astype(object)
    spaced = np.where(np.arange(n) % 2 == 0, labels, " " + labels + " ")   # equal once stripped
    named = np.array([f"orbit-{v}" for v in labels], dtype=object)
    return {"sorted": (None, None), "runs reversed": (np.concatenate(pieces[::-1]), None),
            "coils swapped": (np.concatenate([p for j in range(0, len(pieces) - 1, 2)
                                              for p in (pieces[j + 1], pieces[j])]), None),
            "blank-padded labels": (None, spaced), "text labels": (None, named)}


@pytest.mark.parametrize("layout", ["sorted", "runs reversed", "coils swapped", "blank-padded labels", "text labels"])
def test_label_runs_build_the_event_set_of_the_arrays(tmp_path, sim_columns, layout) -> None:
    order, text = _layouts(sim_columns)[layout]
    f = _write(sim_columns, tmp_path / "E.csv", order, text)
    fast = ev.read_event_columns(f)
    plain = ev.read_events(f)
    assert isinstance(fast["event"], ev._Runs) and isinstance(fast["coil"], ev._Runs)
    for k in ("event", "coil"):
        np.testing.assert_array_equal(np.asarray(fast[k]), plain[k])
        assert np.asarray(fast[k]).dtype == plain[k].dtype == object
    b = ev.field_matrix(fast)
    assert b.flags.c_contiguous and np.shares_memory(b, fast["bx"])           # no copy
    copied = ev.field_matrix({k: np.array(plain[k]) for k in ("bx", "by", "bz")})
    np.testing.assert_array_equal(b, copied)
    _same_events(events_from_columns(fast, source=str(f)), events_from_columns(plain, source=str(f)))
    obj = {k: np.asarray(v) if isinstance(v, ev._Runs) else v for k, v in fast.items()}
    _same_events(events_from_columns(obj, source=str(f)), events_from_columns(plain, source=str(f)))


def test_field_matrix_copies_what_is_not_one_array() -> None:
    b = np.arange(12.0).reshape(4, 3).copy()   # an array owning its memory, as the reader's
    same = ev.field_matrix({"bx": b[:, 0], "by": b[:, 1], "bz": b[:, 2]})
    assert same is b
    for cols in ({"bx": b[:, 0], "by": b[:, 2], "bz": b[:, 1]}, {"bx": b[1:, 0], "by": b[1:, 1], "bz": b[1:, 2]},
                 {"bx": list(b[:, 0]), "by": b[:, 1], "bz": b[:, 2]}):
        got = ev.field_matrix(cols)
        assert not np.shares_memory(got, b)
        np.testing.assert_array_equal(got, np.stack([np.asarray(cols[k], float) for k in ("bx", "by", "bz")], 1))


def _edit_line(src: Path, dst: Path, line: int, column: int, value: str) -> Path:
    from tests.unit.test_inflight_events_reader import _edit

    return _edit(src, dst, line, column, value)


@pytest.mark.parametrize(("line", "column", "value"), [(300, 2, "0.0"), (301, 3, "9.0"), (2, 0, "7"), (500, 1, "B"),
                                                       (40, 2, "1e9"), (1200, 0, "x")])
def test_refusals_and_results_as_with_the_arrays(tmp_path, sim_columns, line, column, value) -> None:
    """Time going back, a current over the limit, labels split or moved: the event set, or the message, of
    the object arrays."""
    f = _edit_line(_write(sim_columns, tmp_path / "E.csv"), tmp_path / "bad.csv", line, column, value)
    try:
        ref = events_from_columns(ev.read_events(f), source=str(f))
    except InputError as exc:
        with pytest.raises(InputError) as got:
            events_from_columns(ev.read_event_columns(f), source=str(f))
        assert str(got.value) == str(exc)
        return
    _same_events(events_from_columns(ev.read_event_columns(f), source=str(f)), ref)


def test_small_pages_restores_numpy_setting() -> None:
    setter = getattr(getattr(getattr(np, "_core", None), "multiarray", None), "_set_madvise_hugepage", None)
    if setter is None:
        pytest.skip("this numpy has no huge-page switch")
    was = setter(True)
    try:
        with ev.small_pages():
            assert setter(False) is False        # off inside
        assert setter(True) is True              # back on after
    finally:
        setter(was)


# --------------------------------------------------------------------------- the CLI summary
def test_cli_summary_is_the_written_files(tmp_path, fitted) -> None:
    d, _ = fitted
    out = tmp_path / "ALIGNMENT.json"
    res = run_cli(["inflight", "fit", str(d / "EVENTS.csv"), "--out", str(out)])
    assert res.code == 0, res.stderr
    assert res.stdout == summarize_file(out, "inflight fit") + "\n"
    assert "alignment deviation: alpha_deg" in res.stdout and math.isfinite(json.loads(out.read_text())["chi2"])
    js = run_cli(["inflight", "fit", str(d / "EVENTS.csv"), "--out", str(out), "--overwrite", "--json"])
    assert js.code == 0 and js.stdout == out.read_text()


# --------------------------------------------------------------------------- the separation
def _separate_formerly(st, t, cur, b, degree):
    """The normal equations of separate_runs as formed before (samples as rows of (m, 3), every product of
    the design formed, sums along axis 0), the rest as separate_runs does it: the exact reference."""
    ends = np.append(st[1:], t.shape[0])
    p, loc, lens = degree + 2, st, ends - st
    t_first, t_last = np.repeat(t[loc], lens), np.repeat(t[loc + lens - 1], lens)
    tau = 2.0 * (t - t_first) / np.where(t_last > t_first, t_last - t_first, 1.0) - 1.0
    x = np.empty((p, t.shape[0]))
    x[0], x[1] = cur, 1.0
    if degree >= 1:
        x[2] = tau
    for k in range(1, degree):
        x[k + 2] = ((2 * k + 1) * tau * x[k + 1] - k * x[k]) / (k + 1)
    bm = np.add.reduceat(b, loc, axis=0) / lens[:, None]
    bc = b - np.repeat(bm, lens, axis=0)
    xtx = np.stack([np.stack([np.add.reduceat(x[i] * x[j], loc) for j in range(p)], -1) for i in range(p)], 1)
    xtb = np.stack([np.add.reduceat(x[i, :, None] * bc, loc, axis=0) for i in range(p)], 1)
    btb = np.stack([np.stack([np.add.reduceat(bc[:, i] * bc[:, j], loc) for j in range(3)], -1)
                    for i in range(3)], 1)
    beta = np.linalg.solve(xtx, xtb)
    inv00 = np.linalg.solve(xtx, np.broadcast_to(np.eye(p)[:, :1], (len(st), p, 1)))[:, 0, 0]
    rss = btb - np.einsum("rpi,rpj->rij", xtb, beta)
    rss = 0.5 * (rss + np.swapaxes(rss, 1, 2))
    cov = rss / (lens - p)[:, None, None] * inv00[:, None, None]
    bg = beta[:, 1:, :].copy()
    bg[:, 0, :] += bm
    return beta[:, 0, :], cov, bg, 1.0 / inv00


@pytest.mark.parametrize("degree", [0, 1, 3, 4])
def test_separation_is_the_former_formulation_bit_for_bit(degree) -> None:
    from fluxcal.inflight.separate import separate_runs

    rng = np.random.default_rng(degree)
    lens = rng.integers(degree + 4, 900, 40)
    st = np.r_[0, np.cumsum(lens)[:-1]]
    n = int(lens.sum())
    t = np.concatenate([np.sort(rng.uniform(0, 20, k)) for k in lens])
    cur = 2.6 * np.sign(np.sin(2 * np.pi * t)) * rng.uniform(0.9, 1.1, n)
    b = rng.normal(0, 30, (n, 3)) + cur[:, None] * rng.normal(0, 5, 3) + rng.normal(0, 1e4, 3)
    got = separate_runs(st, t, cur, b, degree=degree, chunk=2000)
    for name, a, ref in zip(("s", "cov", "background", "information"),
                            (got.s, got.cov, got.background, got.information),
                            _separate_formerly(st, t, cur, b, degree), strict=True):
        np.testing.assert_array_equal(a, ref, err_msg=name)
