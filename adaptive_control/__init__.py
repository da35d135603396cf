"""adaptive_control: adaptive tracking control of robot arms (Arteaga & Tang 2002).

The maths is ROS-free and importable from a notebook:

- :mod:`adaptive_control.robots` -- arm models: the paper's two-link arm in closed form, any
  arm from a URDF; regressors ``Y_a``, ``Y_1``, ``Y_2``;
- :mod:`adaptive_control.trajectory` -- the paper's desired trajectory;
- :mod:`adaptive_control.laws` -- Arteaga-Tang, Yao-Tomizuka and Tomei laws, and four
  baselines (Slotine-Li, composite, PD + gravity, computed torque);
- :mod:`adaptive_control.config` -- parameters, node schemas, the robot resolver;
- :mod:`adaptive_control.simulate` -- the reference closed-loop simulator.

ROS 2 nodes live in :mod:`adaptive_control.nodes` and :mod:`sim_plant`.

Importing the package sets one BLAS thread per process (:mod:`adaptive_control.blas`: the
numbers of a run then do not depend on the machine's cores), unless ``OPENBLAS_NUM_THREADS``
is set.
"""
from .blas import single_threaded

__version__ = '0.1.0'

single_threaded()
