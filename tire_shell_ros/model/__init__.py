"""The report's rolling shell analog: pure numpy/scipy math, no ROS, no files."""

from tire_shell_ros.model.contact_patch import LOSS_LAWS
from tire_shell_ros.model.flags import Flag, flag_names
from tire_shell_ros.model.inverse import deflection_for_load
from tire_shell_ros.model.loss_laws import COMBINED, LossLaw, LossLawError, STRUCTURAL, VISCOUS
from tire_shell_ros.model.loss_registry import law_for, registered_names
from tire_shell_ros.model.solve import (
    contact_onset_deflection,
    FIELD_UNITS,
    Solution,
    SOLUTION_FIELDS,
    solve,
)
from tire_shell_ros.model.tire import Tire

__all__ = [
    'COMBINED', 'contact_onset_deflection', 'deflection_for_load', 'FIELD_UNITS', 'Flag',
    'flag_names', 'law_for', 'LOSS_LAWS', 'LossLaw', 'LossLawError', 'registered_names',
    'Solution', 'SOLUTION_FIELDS', 'solve', 'STRUCTURAL', 'Tire', 'VISCOUS',
]
