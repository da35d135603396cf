"""Simulated arms (plants) behind one interface (:class:`Plant`), and :func:`make_plant`.

- ``builtin`` -- the model's own dynamics: for the closed-form two-link arm the compiled
  RK4 of :class:`adaptive_control.plant.Plant`; for a URDF model the Pinocchio plant;
- ``pinocchio`` -- RK4 of ``pinocchio.aba`` plus the model's friction
  (:class:`~adaptive_control.plants.rigid.RigidPlant`), from the model's URDF;
- ``mujoco`` -- MuJoCo loading the same URDF: an independent physics engine, with URDF
  ``damping`` and ``friction`` as its joint damping and frictionloss
  (:class:`~adaptive_control.plants.mujoco.MujocoPlant`).

Every plant saturates the commanded torque at the model's effort limits (``saturate=True``).
"""
from __future__ import annotations

from .base import Plant, saturate

PLANT_KINDS = ('builtin', 'pinocchio', 'mujoco')


def _urdf_model(model):
    """Return ``model`` if it is a URDF model, else a URDF model of the same arm.

    The latter from its shipped URDF, with the same joint names and Coulomb regularisation.
    """
    from ..robots.urdf import UrdfModel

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
    from ..robots.reyes_kelly import ReyesKelly

    if kind == 'builtin':
        if isinstance(model, ReyesKelly):
            from ..plant import Plant as TwoLinkPlant
            return TwoLinkPlant(model, q0, q_dot0, substeps=substeps, saturate=saturate)
        kind = 'pinocchio'
    if kind == 'pinocchio':
        from .rigid import RigidPlant
        return RigidPlant(_urdf_model(model), q0, q_dot0, substeps=substeps, saturate=saturate)
    if kind == 'mujoco':
        from .mujoco import MujocoPlant
        return MujocoPlant(_urdf_model(model), q0, q_dot0, substeps=substeps, saturate=saturate)
    raise ValueError(f'unknown plant {kind!r}; choose one of {", ".join(PLANT_KINDS)}')


__all__ = ['PLANT_KINDS', 'Plant', 'make_plant', 'saturate']
