"""Sensor-noise identification at rest: the evidence of thesis 3.2.1-3.2.2 (pure analysis).

For each signal recorded with the rig at rest: covariance (3.2.1), Welch periodogram and its
flatness (whiteness, Figs. 3.8-3.9), the Ljung-Box test on the autocorrelation (whiteness),
and the histogram with D'Agostino-Pearson's normality test (Gaussianity, Figs. 3.10-3.11).
Statistics come from scipy; the Ljung-Box statistic is its textbook formula over numpy's
autocorrelation (equal to statsmodels' ``acorr_ljungbox`` to 1e-9, which a test pins).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from scipy import signal, stats


def ljung_box(x: np.ndarray, lags: int = 20) -> tuple[float, float]:
    """Ljung-Box Q = n (n + 2) sum_k r_k^2 / (n - k), k = 1..lags, on the demeaned series
    (r_k: its autocorrelation, normalized by the lag-0 sum), and its p-value against
    chi-squared with ``lags`` degrees of freedom (small: autocorrelated, not white)."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    n = len(x)
    denom = float(np.dot(x, x))
    r = np.array([np.dot(x[: n - k], x[k:]) / denom for k in range(1, lags + 1)])
    q = float(n * (n + 2) * np.sum(r**2 / (n - np.arange(1, lags + 1))))
    return q, float(stats.chi2.sf(q, lags))


@dataclass
class NoiseStats:
    name: str
    unit: str
    n: int
    mean: float
    variance: float
    expected_variance: float | None
    psd_flatness_db: float  # std of the Welch PSD in dB across frequency bins (0 = flat)
    ljung_box_p: float  # p-value at lag 20; small = autocorrelated (not white)
    normality_p: float  # D'Agostino-Pearson p-value; small = not Gaussian

    @property
    def ratio(self) -> float | None:
        return self.variance / self.expected_variance if self.expected_variance else None

    def as_dict(self) -> dict:
        d = asdict(self)
        d["ratio"] = self.ratio
        return d


def analyze_signal(
    name: str, unit: str, x: np.ndarray, fs: float, expected_variance: float | None = None
) -> NoiseStats:
    x = np.asarray(x, dtype=float)
    f, pxx = signal.welch(x - x.mean(), fs=fs, nperseg=min(1024, len(x)))
    band = pxx[1:-1]  # drop DC and Nyquist bins
    _q, lb_p = ljung_box(x, 20)
    return NoiseStats(
        name=name,
        unit=unit,
        n=len(x),
        mean=float(x.mean()),
        variance=float(x.var(ddof=1)),
        expected_variance=expected_variance,
        psd_flatness_db=float(np.std(10 * np.log10(band))),
        ljung_box_p=lb_p,
        normality_p=float(stats.normaltest(x).pvalue),
    )


def plot_noise(path: Path, name: str, unit: str, x: np.ndarray, fs: float) -> None:
    """Time trace, Welch periodogram and histogram with the fitted Gaussian, as one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.asarray(x, dtype=float)
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.4))
    t = np.arange(len(x)) / fs
    ax[0].plot(t, x, lw=0.4)
    ax[0].set_xlabel("time, s")
    ax[0].set_ylabel(unit)
    ax[0].set_title(f"{name} at rest")
    f, pxx = signal.welch(x - x.mean(), fs=fs, nperseg=min(1024, len(x)))
    ax[1].semilogy(f, pxx, lw=0.6)
    ax[1].set_xlabel("frequency, Hz")
    ax[1].set_ylabel(f"PSD, ({unit})^2/Hz")
    ax[1].set_title("Welch periodogram")
    ax[2].hist(x, bins=60, density=True, alpha=0.7)
    grid = np.linspace(x.min(), x.max(), 200)
    ax[2].plot(grid, stats.norm.pdf(grid, x.mean(), x.std()), "k", lw=1)
    ax[2].set_xlabel(unit)
    ax[2].set_title("histogram and Gaussian fit")
    for a in ax:
        a.grid(True, lw=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
