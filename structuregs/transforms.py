"""Former home of the rigid-transform helpers, kept so that older imports still work.

Use :mod:`structuregs.geometry` (numpy) and :mod:`structuregs.model.rotations` (torch).
"""

from structuregs.geometry import (  # noqa: F401
    look_at,
    matrix_to_quat,
    matrix_to_rpy,
    pose,
    quat_to_matrix,
    rpy_to_matrix,
)
