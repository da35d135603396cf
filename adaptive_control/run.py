"""One closed-loop run as arrays: what the simulator returns, a bag decodes to, and the
comparison consumes.

Rows are controller samples. ``tau`` is the commanded torque of each sample; ``tau_applied``
the torque the plant applied (after saturation). ``signals`` are the law's internals by name.
"""
from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class Run:
    """Time series of one run of one law (SI units, radians)."""

    law: str
    t: np.ndarray            # (N,)
    q: np.ndarray            # (N, 2)
    q_dot: np.ndarray        # (N, 2)
    q_d: np.ndarray          # (N, 2)
    q_d_dot: np.ndarray      # (N, 2)
    tau: np.ndarray          # (N, 2) commanded
    tau_applied: np.ndarray  # (N, 2) after saturation
    theta_hat: np.ndarray    # (N, 9)
    theta: np.ndarray        # (9,) true parameters
    tau_max: np.ndarray      # (2,) actuator limits
    signals: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict = field(default_factory=dict)

    @property
    def q_tilde(self) -> np.ndarray:
        """Tracking error ``q - q_d``."""
        return self.q - self.q_d

    @property
    def q_tilde_dot(self) -> np.ndarray:
        """Velocity error ``q_dot - q_d_dot``."""
        return self.q_dot - self.q_d_dot

    @property
    def theta_tilde(self) -> np.ndarray:
        """Parameter error ``theta_hat - theta``."""
        return self.theta_hat - self.theta

    @property
    def theta_tilde_norm(self) -> np.ndarray:
        """``||theta_tilde||`` per sample."""
        return np.linalg.norm(self.theta_tilde, axis=1)

    def columns(self) -> dict[str, np.ndarray]:
        """Named columns for CSV export (the interface contract of ``timeseries.csv``)."""
        cols = {'t': self.t}
        blocks = [('q', self.q), ('q_dot', self.q_dot), ('q_d', self.q_d),
                  ('q_d_dot', self.q_d_dot), ('q_tilde', self.q_tilde),
                  ('q_tilde_dot', self.q_tilde_dot), ('tau', self.tau),
                  ('tau_applied', self.tau_applied), ('theta_hat', self.theta_hat)]
        for name, arr in blocks:
            for j in range(arr.shape[1]):
                cols[f'{name}_{j + 1}'] = arr[:, j]
        cols['theta_tilde_norm'] = self.theta_tilde_norm
        for name, arr in self.signals.items():
            cols[name] = np.asarray(arr)
        return cols

    def to_csv(self, path: str | Path) -> None:
        """Write :meth:`columns` with a header row."""
        cols = self.columns()
        names = list(cols)
        data = np.column_stack([np.asarray(cols[n], dtype=float) for n in names])
        with open(path, 'w', newline='') as f:
            w = csv.writer(f)
            w.writerow(names)
            w.writerows(data.tolist())

    def save_npz(self, path: str | Path) -> None:
        """Lossless binary copy of the run (``Run.load_npz`` reads it back)."""
        extra = {f'signal:{k}': np.asarray(v) for k, v in self.signals.items()}
        np.savez_compressed(path, law=self.law, t=self.t, q=self.q, q_dot=self.q_dot,
                            q_d=self.q_d, q_d_dot=self.q_d_dot, tau=self.tau,
                            tau_applied=self.tau_applied, theta_hat=self.theta_hat,
                            theta=self.theta, tau_max=self.tau_max,
                            meta=json.dumps(self.meta), **extra)

    @classmethod
    def load_npz(cls, path: str | Path) -> 'Run':
        """Read a file written by :meth:`save_npz`."""
        with np.load(path, allow_pickle=False) as z:
            signals = {k[len('signal:'):]: z[k] for k in z.files if k.startswith('signal:')}
            return cls(law=str(z['law']), t=z['t'], q=z['q'], q_dot=z['q_dot'], q_d=z['q_d'],
                       q_d_dot=z['q_d_dot'], tau=z['tau'], tau_applied=z['tau_applied'],
                       theta_hat=z['theta_hat'], theta=z['theta'], tau_max=z['tau_max'],
                       signals=signals, meta=json.loads(str(z['meta'])))
