"""One closed-loop run as arrays.

What the simulator returns, a bag decodes to, and the comparison consumes.

Rows are controller samples; ``n`` joints, ``p`` parameters. ``tau`` is the commanded torque of
each sample; ``tau_applied`` the torque the plant applied (after saturation). ``signals`` are
the law's internals by name. ``joint_names`` and ``param_names`` label the columns (defaults
``joint1 .. joint<n>`` and ``theta_1 .. theta_<p>``, the names of the two-link arm); they are
saved in ``.npz`` files and copied into ``meta``.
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
    q: np.ndarray            # (N, n)
    q_dot: np.ndarray        # (N, n)
    q_d: np.ndarray          # (N, n)
    q_d_dot: np.ndarray      # (N, n)
    tau: np.ndarray          # (N, n) commanded
    tau_applied: np.ndarray  # (N, n) after saturation
    theta_hat: np.ndarray    # (N, p)
    theta: np.ndarray        # (p,) true parameters
    tau_max: np.ndarray      # (n,) actuator limits
    signals: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict = field(default_factory=dict)
    joint_names: tuple[str, ...] | None = None    # (n,), default joint1 .. joint<n>
    param_names: tuple[str, ...] | None = None    # (p,), default theta_1 .. theta_<p>
    param_units: tuple[str, ...] | None = None    # (p,) SI units, optional (plot labels)

    def __post_init__(self):
        q = np.asarray(self.q)
        n = q.shape[1] if q.ndim == 2 else np.asarray(self.tau_max).size
        th = np.asarray(self.theta)
        p = th.size if th.ndim == 1 else np.asarray(self.theta_hat).shape[-1]
        self.joint_names = _names('joint_names', self.joint_names, n,
                                  [f'joint{j + 1}' for j in range(n)])
        self.param_names = _names('param_names', self.param_names, p,
                                  [f'theta_{k + 1}' for k in range(p)])
        if self.param_units is not None:
            self.param_units = tuple(str(u) for u in self.param_units)
            if len(self.param_units) != p:
                raise ValueError(f'run {self.law!r}: param_units has {len(self.param_units)} '
                                 f'entries for {p} parameters')
        if self.meta is None:
            self.meta = {}
        self.meta['joint_names'] = list(self.joint_names)
        self.meta['param_names'] = list(self.param_names)

    @property
    def n(self) -> int:
        """Number of joints (columns of ``q``)."""
        return len(self.joint_names)

    @property
    def p(self) -> int:
        """Number of parameters (columns of ``theta_hat``)."""
        return len(self.param_names)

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
        """Named columns for CSV export (the interface contract of ``timeseries.csv``).

        ``t``; per joint ``j = 1 .. n`` (1-based) blocks ``q_j``, ``q_dot_j``, ``q_d_j``,
        ``q_d_dot_j``, ``q_tilde_j``, ``q_tilde_dot_j``, ``tau_j``, ``tau_applied_j``; then
        ``theta_hat_1 .. theta_hat_p``, ``theta_tilde_norm`` and the law's signals by name.
        """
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
        if self.param_units is not None:   # absent: read back as None
            extra['param_units'] = np.array(self.param_units, dtype=str)
        np.savez_compressed(path, law=self.law, t=self.t, q=self.q, q_dot=self.q_dot,
                            q_d=self.q_d, q_d_dot=self.q_d_dot, tau=self.tau,
                            tau_applied=self.tau_applied, theta_hat=self.theta_hat,
                            theta=self.theta, tau_max=self.tau_max,
                            joint_names=np.array(self.joint_names, dtype=str),
                            param_names=np.array(self.param_names, dtype=str),
                            meta=json.dumps(self.meta), **extra)

    @classmethod
    def load_npz(cls, path: str | Path) -> 'Run':
        """Read a file written by :meth:`save_npz` (files without names get the defaults)."""
        with np.load(path, allow_pickle=False) as z:
            signals = {k[len('signal:'):]: z[k] for k in z.files if k.startswith('signal:')}

            def names(key):
                return tuple(str(v) for v in z[key].tolist()) if key in z.files else None

            return cls(law=str(z['law']), t=z['t'], q=z['q'], q_dot=z['q_dot'], q_d=z['q_d'],
                       q_d_dot=z['q_d_dot'], tau=z['tau'], tau_applied=z['tau_applied'],
                       theta_hat=z['theta_hat'], theta=z['theta'], tau_max=z['tau_max'],
                       signals=signals, meta=json.loads(str(z['meta'])),
                       joint_names=names('joint_names'), param_names=names('param_names'),
                       param_units=names('param_units'))


def _names(what: str, given, count: int, default: list[str]) -> tuple[str, ...]:
    """``given`` as a tuple of ``count`` distinct non-empty strings, or ``default``."""
    if given is None:
        return tuple(default)
    names = tuple(str(v) for v in given)
    if len(names) != count:
        raise ValueError(f'{what}: {len(names)} names for {count} columns: {list(names)}')
    if len(set(names)) != len(names) or not all(names):
        raise ValueError(f'{what}: names must be distinct and non-empty, got {list(names)}')
    return names
