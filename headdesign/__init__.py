"""headdesign: multibody design studies for biomimetic binocular camera heads.

Parametric designs (TOML) -> generated URDFs -> Pinocchio models -> torque and inertia
studies, reported in ``report/``. SI units throughout (m, kg, s, rad, N·m).
"""

__version__ = "0.1.0"

from .errors import DesignError, HeadDesignError, InertiaError, InputError, StudyError  # noqa: E402
