"""fluxcal.simulate: simulators of every experiment, each with its known truth.

The true rotations the simulators build their data from are exported here for the demo and the tests
(:func:`rotation_truth`: spacecraft -> sensor-mirror frame per sample; :func:`c_epsilon_truth`: Cε of eq. 3).
"""

from fluxcal.simulate._truth import c_epsilon_truth, rotation_truth

__all__ = ["c_epsilon_truth", "rotation_truth"]
