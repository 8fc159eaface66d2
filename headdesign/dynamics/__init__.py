"""Stage 2, the dynamics: how the head (or any robot) moves and what that costs in torque.

Takes in a design (from :mod:`headdesign.design`) or any URDF, and motion profiles. Gives out a
:class:`RobotModel` (Pinocchio, with named joints and frames), trajectories as exact
piecewise polynomials, torque studies (RNEA, peak, RMS, work, readouts), the load each joint
carries (CRBA inertia, CoM distance, the Fig. 4 split) and the inertial parameters and
factored joint-torque regressor that give the torques of many designs in one product.
Imports only :mod:`headdesign.design` of the stages.

Modules: :mod:`~.model`, :mod:`~.trajectory`, :mod:`~.profile` (study-file profiles),
:mod:`~.torque`, :mod:`~.load_properties`, :mod:`~.inertial_basis`, :mod:`~.regressor`,
:mod:`~.torque_study` (``kind = "torque"`` files).
"""

from .inertial_basis import PARAMETERS, InertialBasis, build_inertial_basis, set_dynamic_parameters
from .load_properties import LoadProperties, compute_axis_split, compute_load_com, compute_load_properties, design_load_solids
from .model import RobotModel, build_head_model, build_model_from_xml, example_robot_urdf, load_urdf
from .profile import PROFILE_KINDS, ProfileSpec, read_profile, read_profile_study
from .regressor import Regressor, build_regressor
from .torque import TorqueResult, check_within_limits, compute_readouts, compute_torque_study, compute_torques
from .torque_study import TorqueStudy, UrdfSource, load_torque_study, run_torque_study
from .trajectory import (
    Trajectory,
    build_ramp_cruise,
    build_s_curve,
    build_saccade,
    build_spline,
    build_trapezoid,
    load_csv,
)

__all__ = [
    "PARAMETERS", "PROFILE_KINDS",
    "InertialBasis", "LoadProperties", "ProfileSpec", "Regressor", "RobotModel", "TorqueResult", "TorqueStudy", "Trajectory",
    "UrdfSource",
    "build_head_model", "build_inertial_basis", "build_model_from_xml", "build_ramp_cruise", "build_regressor", "build_s_curve",
    "build_saccade", "build_spline", "build_trapezoid", "check_within_limits", "compute_axis_split", "compute_load_com", "compute_load_properties",
    "compute_readouts", "compute_torque_study", "compute_torques", "design_load_solids", "example_robot_urdf", "load_csv",
    "load_torque_study", "load_urdf", "read_profile", "read_profile_study", "run_torque_study", "set_dynamic_parameters",
]
