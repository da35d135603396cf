"""Simulated arms (plants) behind one interface (:class:`Plant`), and :func:`make_plant`.

- ``builtin`` -- the model's own dynamics: for the closed-form two-link arm the compiled
  RK4 of :class:`~adaptive_control.plants.two_link.TwoLinkPlant`; for a URDF model the
  Pinocchio plant;
- ``pinocchio`` -- ``pinocchio.aba`` plus the model's friction, the friction implicit (IMEX
  Runge-Kutta: stable under stiff Coulomb friction; :class:`~adaptive_control.plants.rigid.
  RigidPlant`), from the model's URDF;
- ``mujoco`` -- MuJoCo loading the same URDF: an independent physics engine, with URDF
  ``damping`` and ``friction`` as its joint damping and frictionloss
  (:class:`~adaptive_control.plants.mujoco.MujocoPlant`).

Every plant saturates the commanded torque at the model's effort limits (``saturate=True``).
"""
from __future__ import annotations

import math

import numpy as np

from ..robots.reyes_kelly import ReyesKelly
from .base import Plant, saturate
from .two_link import TwoLinkPlant
from .rigid import RigidPlant

PLANT_KINDS = ('builtin', 'pinocchio', 'mujoco')

#: Longest plant integration step (s) of sampled runs with the default ``substeps`` plant
#: parameter (10): 0.1 ms, i.e. 10 RK4 sub-steps per period at the paper's 1 kHz.
PLANT_STEP_S = 1e-4


def plant_substeps(rate: float, plant_params: dict | None = None) -> int:
    """Return the plant RK4 sub-steps per controller period: the step is fixed in seconds.

    The step is at most ``h = 1 ms / substeps`` with ``substeps`` the plant parameter read as
    the count at the paper's 1 kHz (10 in every shipped config: ``h =``
    :data:`PLANT_STEP_S`), so the plant is integrated alike at every controller rate::

        substeps(rate) = max(1, ceil(substeps * 1000 Hz / rate))    # ceil(10000 / rate)

    (10 at 1 kHz, 40 at 250 Hz, 1 at 10 kHz and above). The offline simulator
    (:func:`adaptive_control.simulate.simulate`), the studies and the ``sim_plant`` node all
    use it, so a lock-step run through ROS integrates as the offline run at every rate.
    """
    if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
        raise ValueError(f'rate must be a finite number > 0 (Hz), got {rate!r}')
    base = (plant_params or {}).get('substeps')
    base = 1e-3 / PLANT_STEP_S if base is None else float(base)
    return max(1, int(math.ceil(base * 1000.0 / rate - 1e-9)))


def _urdf_model(model):
    """Return ``model`` if it is a URDF model, else a URDF model of the same arm.

    The latter from its shipped URDF, with the same joint names and Coulomb regularisation.
    """
    from ..robots.urdf import UrdfModel  # (lazy: Pinocchio, for a URDF model only)

    if isinstance(model, UrdfModel):
        return model
    if getattr(model, 'urdf', None) is None:
        raise ValueError(f'robot {model.name!r} has no URDF: the pinocchio and mujoco plants '
                         'need one')
    return UrdfModel.from_string(model.urdf, v_c=model.v_c)


def make_plant(kind: str, model, q0=None, q_dot0=None, substeps: int = 10,
               saturate: bool = True) -> Plant:
    """Return a plant of ``kind`` (:data:`PLANT_KINDS`) for the arm ``model`` (a RobotModel).

    ``q0``, ``q_dot0`` default to zeros; ``substeps`` integration steps per period.
    """
    if kind == 'builtin':
        if isinstance(model, ReyesKelly):
            return TwoLinkPlant(model, q0, q_dot0, substeps=substeps, saturate=saturate)
        kind = 'pinocchio'
    if kind == 'pinocchio':
        return RigidPlant(_urdf_model(model), q0, q_dot0, substeps=substeps, saturate=saturate)
    if kind == 'mujoco':
        from .mujoco import MujocoPlant  # (lazy: MuJoCo, for this engine only)
        return MujocoPlant(_urdf_model(model), q0, q_dot0, substeps=substeps, saturate=saturate)
    raise ValueError(f'unknown plant {kind!r}; choose one of {", ".join(PLANT_KINDS)}')


def payload_change(kind: str, model, mass: float, link: str | None = None,
                   offset=(0.0, 0.0, 0.0), substeps: int = 10, saturate: bool = True):
    """Return ``change(plant) -> plant``: the plant of ``kind`` with a payload from now on.

    The payload is a mass on ``link`` at ``offset`` (:func:`~adaptive_control.robots.urdf.
    with_payload`). Everything is built here, before the run: ``change`` only switches. For
    the closed-form two-link arm on the ``builtin`` engine it sets the closed form's ``theta``
    to that of the arm with the payload (the URDF with and without it, each in the closed
    form's coordinates, :meth:`~adaptive_control.robots.urdf.UrdfModel.aligned_to`: the
    payload must lie on the link's line, as the closed form assumes); for every other plant it
    is a new plant of the URDF with the payload, started at the current state.
    """
    from ..robots.urdf import UrdfModel, with_payload  # (lazy: Pinocchio)

    urdf = _urdf_model(model)
    text = with_payload(urdf.urdf, mass, link, offset, tuple(model.joint_names),
                        source=urdf.source)
    source = f'{urdf.source} + payload'
    if kind != 'builtin' or not isinstance(model, ReyesKelly):
        loaded = UrdfModel(text, source, v_c=model.v_c)
    if kind == 'builtin' and isinstance(model, ReyesKelly):
        coords = {'split_gravity': True, 'zero_params': ('link1.mx', 'link2.mx')}
        before = UrdfModel(urdf.urdf, urdf.source, v_c=model.v_c, **coords)
        try:
            after = UrdfModel(text, source, v_c=model.v_c, **coords)
            delta = after.aligned_to(model).theta - before.aligned_to(model).theta
        except ValueError as exc:
            raise ValueError(f"parameter 'payload.offset': the closed-form arm takes a payload "
                             f'on the line of its link only ({exc})') from None
        theta = np.asarray(model.theta, dtype=float) + delta

        def change(plant):
            plant.set_theta(theta)
            return plant
        return change
    heavier = make_plant('pinocchio' if kind == 'builtin' else kind, loaded,
                         substeps=substeps, saturate=saturate)

    def change(plant):
        heavier.reset(plant.q, plant.q_dot)
        heavier.set_effort_limits(plant.tau_max)
        return heavier
    return change


__all__ = ['PLANT_KINDS', 'PLANT_STEP_S', 'plant_substeps', 'Plant', 'TwoLinkPlant', 'make_plant',
           'payload_change', 'saturate']
