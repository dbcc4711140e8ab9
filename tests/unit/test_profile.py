"""The SELENE LMAG profile carries the paper's tables; a new instrument needs only a file."""

from __future__ import annotations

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
