"""The SELENE LMAG profile carries the paper's tables; a new instrument needs only a file."""

from __future__ import annotations

import re

import numpy as np
import pytest

from fluxcal.errors import InputError
from fluxcal.profile import builtin_profiles, load_profile


def test_selene_profile_matches_paper_tables():
    """Tables 1, 6, 7 and section 3 of the seed paper."""
    p = load_profile("selene-lmag")
    assert p.adc_bits == 16 and p.sampling_rate_Hz == 32.0
    assert [p.ranges[i].dynamic_range_nT for i in range(4)] == [64, 256, 1024, 65536]
    np.testing.assert_allclose(p.ranges[1].sensitivity, [0.00917, 0.00932, 0.00914])
    np.testing.assert_allclose(p.ranges[0].offset_nT, [0.0, -0.5, -1.7])
    np.testing.assert_allclose(p.position_m, [11.724, 0, 0])
    assert p.coils["A"].max_current_A == 2.6
    assert (p.digit_min, p.digit_max) == (-32768, 32767)
    assert "selene-lmag" in builtin_profiles()


def test_second_instrument_from_a_file(tmp_path):
    src = load_profile("selene-lmag").source
    from importlib import resources

    text = resources.files("fluxcal.profiles").joinpath(f"{src}.toml").read_text()
    f = tmp_path / "other.toml"
    f.write_text(text.replace('name = "selene-lmag"', 'name = "other-mag"').replace("adc_bits = 16", "adc_bits = 20"))
    p = load_profile(f)
    assert p.name == "other-mag" and p.digit_max == (1 << 19) - 1


def test_unknown_profile_is_a_clear_error():
    with pytest.raises(InputError, match="built-in profile"):
        load_profile("no-such-instrument")


# --------------------------------------------------------------------------- instruments as data
_MINIMAL = '''
name = "mag-20"
adc_bits = 20
sampling_rate_Hz = 8.0
[ranges.0]
dynamic_range_nT = 1000.0
resolution_nT = 0.002
sensitivity_nT_per_digit = [0.002, 0.002, 0.002]
sensitivity_sigma = [0.0, 0.0, 0.0]
offset_nT = [1.0, -2.0, 0.5]
offset_sigma_nT = [0.1, 0.1, 0.1]
[ranges.1]
dynamic_range_nT = 60000.0
resolution_nT = 0.12
sensitivity_nT_per_digit = [0.12, 0.12, 0.12]
sensitivity_sigma = [0.0, 0.0, 0.0]
offset_nT = [0.0, 0.0, 0.0]
offset_sigma_nT = [1.0, 1.0, 1.0]
'''


def _minimal(tmp_path, extra: str = ""):
    f = tmp_path / "mag-20.toml"
    f.write_text(_MINIMAL + extra)
    return load_profile(f)


def test_profile_without_coils_mounting_alignment_loads(tmp_path):
    """A third instrument described only by a file: 20-bit ADC, two ranges, no coils, no mounting."""
    p = _minimal(tmp_path)
    assert p.capabilities == frozenset()
    assert (p.digit_min, p.digit_max) == (-(1 << 19), (1 << 19) - 1)
    assert p.coils == {} and p.position_m is None and p.attitude_deg is None and p.sensor_angles_deg is None
    assert p.sensors == ("mag-20",) and p.default_range == 0 and p.noise_level_nT is None
    np.testing.assert_array_equal(p.ranges[0].offset_nT, [1.0, -2.0, 0.5])
    np.testing.assert_array_equal(p.ranges[1].sensitivity_nT_per_digit, p.ranges[1].sensitivity)
    # generic metadata that names this instrument, never SELENE
    m = p.metadata
    assert "SELENE" not in str(m.to_dict()) and m.mission_group == "MAG" and m.logical_source == "mag_20_l1"


@pytest.mark.parametrize("caps,table", [(("coils",), "[coils]"), (("mounting",), "[mounting]"),
                                        (("alignment", "mounting"), "[alignment]")])
def test_commands_needing_a_missing_table_refuse(tmp_path, caps, table):
    p = _minimal(tmp_path)
    with pytest.raises(InputError) as exc:
        p.require(*caps, command="inflight fit")
    msg = str(exc.value)
    assert msg.startswith(str(tmp_path / "mag-20.toml")) and table in msg and "inflight fit" in msg
    assert "\n" not in msg


def test_library_entry_points_refuse_a_profile_without_coils(tmp_path):
    from fluxcal.inflight import budget_for_profile, coil_fields
    from fluxcal.offsets.campaign import load_sensitivities

    p = _minimal(tmp_path)
    with pytest.raises(InputError, match=r"\[coils\]"):
        coil_fields(p)
    with pytest.raises(InputError, match=r"\[coils\]"):
        budget_for_profile(p)
    with pytest.raises(InputError, match=r"\[alignment\].*without --ground"):
        load_sensitivities(p)            # sensor-flip offsets need Cε: from --ground or the profile


def test_selene_capabilities_and_values_from_the_profile():
    p = load_profile("selene-lmag")
    assert {"alignment", "mounting", "coils", "ground", "samc_waveform", "temperature"} <= p.capabilities
    assert p.require("coils", "mounting") is p
    assert p.ground_temperature_C == 20.0 and p.sensitivity_reference_C == 14.7 and p.noise_level_nT == 0.1
    assert p.sensors == ("MGF-S",)
    from fluxcal.geometry import c_epsilon

    np.testing.assert_array_equal(p.c_epsilon, c_epsilon(p.sensor_angles_rad[:3], p.sensor_angles_rad[3:]))
    np.testing.assert_allclose(np.degrees(p.sensor_angles_rad[3]), 0.481)


def test_output_metadata_drives_the_l1_attributes(tmp_path):
    """The [output] table reaches the CDF writer's global attributes (SELENE's are what it always wrote)."""
    from fluxcal.pipeline.writers import _global_attrs

    g = _global_attrs({"instrument": "selene-lmag", "output": "x.cdf"}, as_lists=False)
    assert g["Source_name"] == "SELENE>SELenological and ENgineering Explorer" and g["Mission_group"] == "SELENE"
    assert g["Logical_source"] == "selene_lmag_l1" and g["Descriptor"] == "SELENE-LMAG>fluxgate magnetometer"
    gi = _global_attrs({"instrument": "imap-mag"}, as_lists=False)
    assert gi["Mission_group"] == "IMAP" and "SELENE" not in str(gi)
    p = _minimal(tmp_path, '[output]\nsource_name = "X>Example"\nmission_group = "X"\npi_name = "A. Person"\n')
    assert p.metadata.source_name == "X>Example" and p.metadata.pi_name == "A. Person"
    assert p.metadata.logical_source == "mag_20_l1"          # the unset keys keep their defaults
    gu = _global_attrs({"instrument": "not-a-profile"}, as_lists=False)
    assert gu["Mission_group"] == "NOT" and "SELENE" not in str(gu)
    from fluxcal.pipeline.writers import _range_attrs

    assert int(_range_attrs({"instrument": str(tmp_path / "mag-20.toml")})["VALIDMAX"][0]) == 1   # two ranges
    assert int(_range_attrs({"instrument": "selene-lmag"})["VALIDMAX"][0]) == 3


@pytest.mark.parametrize("extra,fragment", [
    ('[output]\nsource = "x"\n', "[output] key 'source'"),
    ("[output]\nmission_group = 3\n", "mission_group"),
    ("[mounting]\nposition_m = [1.0, 2.0]\nattitude_deg = [0.0, 0.0, 0.0]\n", "position_m"),
])
def test_malformed_optional_tables_are_refused(tmp_path, extra, fragment):
    with pytest.raises(InputError, match=re.escape(fragment)):
        _minimal(tmp_path, extra)


def test_adc_bits_out_of_range_refused(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text(_MINIMAL.replace("adc_bits = 20", "adc_bits = 1"))
    with pytest.raises(InputError, match="adc_bits"):
        load_profile(f)


def test_load_profile_has_no_default_instrument():
    with pytest.raises(TypeError):
        load_profile()  # type: ignore[call-arg]
