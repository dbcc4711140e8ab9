"""End-to-end accuracy of a calibrated L1 file against the field that produced it.

The demo simulates raw digits from a known spacecraft-frame field, calibrates them with
``fluxcal apply`` and measures here how far the calibrated field lies from the truth.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fluxcal.pipeline.l1 import L1Data

__all__ = ["EndToEndAccuracy", "end_to_end_accuracy"]


@dataclass(frozen=True)
class EndToEndAccuracy:
    """Calibrated minus true field, spacecraft frame, over the good (quality = 0) samples.

    Attributes
    ----------
    truth_sc : ndarray, shape (N, 3), nT
        The true spacecraft-frame field of every L1 sample.
    rms_nT : ndarray, shape (3,)
        RMS error per component over the good samples.
    systematic_rms_nT : ndarray, shape (3,)
        RMS of the error's means over ``average_s`` blocks (the part that noise does not explain).
    mean_reported_sigma_nT : ndarray, shape (3,)
        Mean of the L1's one-sigma uncertainty over the good samples: the total one
        (``sigma_total_sc``, calibration and sensor noise) when the L1 carries it, the rms error's
        counterpart; else the calibration-only ``sigma_sc`` (see ``sigma_kind``).
    average_s : float
        Length of the averaging blocks (s).
    good : int
        Number of good samples.
    samples : int
        Number of samples.
    sigma_kind : str
        Which sigma ``mean_reported_sigma_nT`` is.
    pull_std_total : ndarray, shape (3,)
        Standard deviation of ``(L1 − truth) / σ_total`` over the good samples: near 1 when the total
        sigma (calibration and sensor noise) is honest; NaN when the L1 carries no total sigma.
    pull_std_calibration : ndarray, shape (3,)
        Standard deviation of ``(L1 − seen) / σ_calibration``, ``seen`` the true field plus the
        simulated sensor noise (what an exact calibration would return, up to quantization): the
        calibration-only error against the calibration-only sigma, near 1 when that sigma is honest;
        NaN when no ``seen_sc`` was given.
    """

    truth_sc: np.ndarray
    rms_nT: np.ndarray
    systematic_rms_nT: np.ndarray
    mean_reported_sigma_nT: np.ndarray
    average_s: float
    good: int
    samples: int
    sigma_kind: str = "calibration only: excludes the sensor noise"
    pull_std_total: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    pull_std_calibration: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))


def end_to_end_accuracy(l1: L1Data, truth_sc: np.ndarray, rate_Hz: float, average_s: float = 60.0,
                        seen_sc: np.ndarray | None = None) -> EndToEndAccuracy:
    """Compare an L1 file's spacecraft-frame field with the truth, sample by sample.

    Parameters
    ----------
    l1 : L1Data
        The calibrated file (:func:`fluxcal.pipeline.l1.read_l1`).
    truth_sc : ndarray, shape (N, 3), nT
        The true field at the L1's samples, spacecraft frame.
    rate_Hz : float
        Sampling rate (sets the number of samples in an averaging block).
    average_s : float
        Block length for the systematic error (s).
    seen_sc : ndarray, shape (N, 3), nT, optional
        The true field plus the simulated sensor noise, spacecraft frame (for the calibration-only
        sigma check).
    """
    truth = np.asarray(truth_sc, float)
    good = l1.good
    err = l1.b_sc[good] - truth[good]
    rms = np.sqrt(np.mean(err ** 2, axis=0))
    m = int(average_s * rate_Hz)
    nb = err.shape[0] // m
    sys_rms = np.sqrt(np.mean(err[: nb * m].reshape(nb, m, 3).mean(axis=1) ** 2, axis=0)) if nb else rms
    total = getattr(l1, "sigma_total_sc", None)
    if total is not None:
        sig = np.nanmean(np.asarray(total)[good], axis=0)
        kind = "total: calibration and sensor noise"
    else:
        sig = np.nanmean(l1.sigma_sc[good], axis=0)
        kind = "calibration only: excludes the sensor noise"
    pull_total = (np.std(err / np.asarray(total)[good], axis=0) if total is not None else np.full(3, np.nan))
    if seen_sc is not None:
        pull_cal = np.std((l1.b_sc[good] - np.asarray(seen_sc, float)[good]) / l1.sigma_sc[good], axis=0)
    else:
        pull_cal = np.full(3, np.nan)
    return EndToEndAccuracy(truth, rms, sys_rms, sig, average_s, int(good.sum()), int(good.size), kind,
                            pull_total, pull_cal)
