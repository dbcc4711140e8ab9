"""The seed paper's published ground-calibration values (Shimizu et al. 2008, section 2.1).

Source: Shimizu, H., et al.: Ground calibration of the high-sensitivity SELENE lunar magnetometer LMAG,
Earth Planets Space, 60, 353–363, 2008.

Transcribed from Tables 2-6 exactly as printed (misprints included), for the reference tests,
the ours-vs-paper report rows and the simulator's default truth.  Angles in degrees,
sensitivities in nT/digit.
"""

from __future__ import annotations

__all__ = ["TABLE2_APPLIED_NT", "TABLE3_SENSOR_DEG", "TABLE4_COIL_DEG", "TABLE5_INTERAXIS_DEG",
           "TABLE6_SENSITIVITY", "EQ6_SETUPS"]

#: Eq. (6): K of setups 1-3 (coil-mirror -> sensor-mirror frame).
EQ6_SETUPS = {
    "1": [[0, 0, -1], [0, 1, 0], [1, 0, 0]],
    "2": [[0, 0, -1], [-1, 0, 0], [0, 1, 0]],
    "3": [[0, 1, 0], [-1, 0, 0], [0, 0, 1]],
}

#: Table 2: applied field magnitudes per range (each non-zero one also with the opposite sign), nT.
TABLE2_APPLIED_NT = {0: [0, 10, 20, 40, 60], 1: [0, 80, 160, 240], 2: [0, 300, 600, 900], 3: [0, 25000, 50000]}

#: Table 3: sensor-mirror angles (φx, φy, φz, θx, θy, θz), degrees; key "avg" = average of ranges 1-3.
TABLE3_SENSOR_DEG = {
    0: [0.376, 0.023, -0.373, 0.345, 0.359, -0.263],
    1: [0.339, -0.032, -0.364, 0.496, 0.333, -0.031],
    2: [0.337, -0.036, -0.379, 0.469, 0.319, -0.034],
    3: [0.309, -0.035, -0.387, 0.478, 0.320, -0.060],
    "avg": [0.328, -0.035, -0.377, 0.481, 0.324, -0.041],
}

#: Table 4: coil-mirror angles (ϕx, ϕy, ϕz, λx, λy, λz), degrees; "avg" = average of ranges 1-3.
TABLE4_COIL_DEG = {
    0: [0.000, 0.060, 0.065, -0.099, 0.338, -0.133],
    1: [0.175, -0.043, -0.036, 0.140, 0.321, -0.290],
    2: [0.168, -0.051, -0.049, 0.131, 0.308, -0.295],
    3: [0.169, -0.046, -0.050, 0.129, 0.324, -0.306],
    "avg": [0.171, -0.047, -0.045, 0.133, 0.318, -0.297],
}

#: Table 5: angles between the axes (XY, YZ, ZX), degrees.
TABLE5_INTERAXIS_DEG = {"sensor": [89.61, 89.73, 89.89], "coil": [89.84, 89.98, 89.97]}

#: Table 6: sensitivities and their ± (x, y, z), nT/digit.
TABLE6_SENSITIVITY = {
    0: ([0.00229, 0.00232, 0.00228], [0.000002, 0.000004, 0.000005]),
    1: ([0.00917, 0.00932, 0.00914], [0.000001, 0.000003, 0.000002]),
    2: ([0.03681, 0.03725, 0.03656], [0.000844, 0.000022, 0.000013]),
    3: ([2.088, 2.122, 2.086], [0.0012, 0.0012, 0.0006]),
}
