"""EMG-driven musculoskeletal torque model of Xu et al. 2023, Section 2 (eqs. (1)-(6)).

* :mod:`~aan.musculo.geometry` — MyoLeg right-leg muscle lengths and moment arms,
  tabulated once (MuJoCo) and interpolated (numpy and a compiled kernel);
* :mod:`~aan.musculo.parameters` — F0 (MyoLeg), l0, l_ts, φ0 (Rajagopal 2016), Thelen 2003 curves;
* :mod:`~aan.musculo.hill` — the Hill-type muscle-tendon unit, eqs. (2)-(4);
* :mod:`~aan.musculo.channels` — the paper's 9 EMG channels → 14 muscles;
* :mod:`~aan.musculo.model` — joint torques (eq. (5)) and static optimisation;
* :mod:`~aan.musculo.calibration` — eq. (6): fit A (eq. (1)) and α (eq. (2)) by BFGS.

Requires the ``musculo`` extra (mujoco, myo-sim) only to build the geometry table
the first time; later processes read the disk cache.
"""

from .calibration import EMGTorqueEstimator
from .channels import CHANNELS, channel_matrix
from .geometry import MUSCLES, GridSpec, MuscleGeometry, MyoLegKinematics, geometry_eval, load_geometry
from .hill import mtu_force, mtu_force_parts
from .model import MuscleModel, muscle_torque
from .parameters import HillConstants, MuscleParameters

__all__ = [
    "CHANNELS", "MUSCLES", "EMGTorqueEstimator", "GridSpec", "HillConstants", "MuscleGeometry",
    "MuscleModel", "MuscleParameters", "MyoLegKinematics", "channel_matrix", "geometry_eval",
    "load_geometry", "mtu_force", "mtu_force_parts", "muscle_torque",
]
