"""Channel and secrecy-rate model of Sec. II-A, Eqs. (1)-(8).

Every function is pure and vectorised: positions may be scalars or numpy arrays that
broadcast against each other.

| paper            | code                | unit            |
|------------------|---------------------|-----------------|
| x[t], y[t]       | ``x, y``            | m               |
| x_e[t], y_e[t]   | ``xe, ye``          | m               |
| H                | ``altitude``        | m               |
| d_u, d_e         | ``distance_*``      | m               |
| β0               | ``beta0``           | linear (from dB)|
| P                | ``power``           | W (from dBm)    |
| σ² (δ² in text)  | ``noise``           | W (from dBm)    |
| h_u, h_e         | ``channel_gain``    | linear          |
| R_u, R_e, R_sec  | ``rate``, ``secrecy_rate`` | bit/s/Hz for log base 2 (D2) |

**Same bits on every CPU.** numpy picks its ``log1p`` / ``power`` loops by the CPU's SIMD
features (AVX-512 on one machine, AVX2 on another), and their last bits differ: the Sec. IV
secrecy table had 560 of 11,025 entries differing by up to 1.8e-15 with AVX-512 disabled
(``NPY_DISABLE_CPU_FEATURES=X86_V4``). The transcendental steps here therefore use Python's
``math`` functions (the C library, one value at a time, over the distinct arguments only);
``+ - * / sqrt`` are correctly rounded IEEE operations in every numpy loop.
"""

from __future__ import annotations

import math

import numpy as np


def _elementwise(fn, x):
    """fn (a ``math`` function) on every element of x, evaluated once per distinct value;
    an overflow gives inf (the table checks of :mod:`replication.model.mdp` refuse it)."""
    def safe(v):
        try:
            return fn(v)
        except OverflowError:
            return math.inf
        except ValueError:  # domain error, e.g. log1p(-2)
            return math.nan

    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        return np.float64(safe(float(a)))
    uniq, inverse = np.unique(a, return_inverse=True)
    vals = np.fromiter((safe(v) for v in uniq.tolist()), dtype=float, count=uniq.size)
    return vals[inverse].reshape(a.shape)


def db_to_linear(db):
    """Convert a power ratio from dB to linear scale: 10^(dB/10)."""
    return _elementwise(lambda v: math.pow(10.0, v), np.asarray(db, dtype=float) / 10.0)


def dbm_to_watt(dbm):
    """Convert a power from dBm to W: 10^((dBm - 30)/10)."""
    return _elementwise(lambda v: math.pow(10.0, v), (np.asarray(dbm, dtype=float) - 30.0) / 10.0)


def distance_uav_gu(x, y, altitude):
    """Eq. (1): d_u = sqrt(x² + y² + H²), UAV-GU distance with the GU at the origin."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    return np.sqrt(x * x + y * y + altitude * altitude)


def distance_uav_eave(x, y, xe, ye, altitude):
    """Eq. (2): d_e = sqrt((x - x_e)² + (y - y_e)² + H²), UAV-eavesdropper distance."""
    dx = np.asarray(x, dtype=float) - np.asarray(xe, dtype=float)
    dy = np.asarray(y, dtype=float) - np.asarray(ye, dtype=float)
    return np.sqrt(dx * dx + dy * dy + altitude * altitude)


def channel_gain(distance, beta0):
    """Eqs. (3)-(4): h = β0 / d², LoS free-space gain with β0 at the 1 m reference distance."""
    d = np.asarray(distance, dtype=float)
    return beta0 / (d * d)


def rate(gain, power, noise, log_base=2.0):
    """Eqs. (5)-(6): R = log(1 + P h / σ²) in the chosen log base (D2)."""
    snr = power * np.asarray(gain, dtype=float) / noise
    return _elementwise(math.log1p, snr) / math.log(log_base)


def secrecy_rate(rate_user, rate_eave):
    """Eq. (7): R_sec = [R_u - R_e]^+ ."""
    return np.maximum(np.asarray(rate_user, dtype=float) - np.asarray(rate_eave, dtype=float), 0.0)


def average_secrecy_rate(secrecy_rates, axis=-1):
    """Eq. (8): R_sec^avg = (1/N) Σ_t R_sec[t], averaged over the slot axis."""
    return np.mean(np.asarray(secrecy_rates, dtype=float), axis=axis)


def secrecy_rate_at(x, y, xe, ye, scenario):
    """Eqs. (1)-(7) chained for a :class:`~replication.config.ScenarioConfig`."""
    beta0 = db_to_linear(scenario.beta0_db)
    power = dbm_to_watt(scenario.tx_power_dbm)
    noise = dbm_to_watt(scenario.noise_dbm)
    h = scenario.altitude_m
    r_u = rate(channel_gain(distance_uav_gu(x, y, h), beta0), power, noise, scenario.log_base)
    r_e = rate(channel_gain(distance_uav_eave(x, y, xe, ye, h), beta0), power, noise,
               scenario.log_base)
    return secrecy_rate(r_u, r_e)
