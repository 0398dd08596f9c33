"""Inputs that used to pass and fail later for an unrelated reason (issue 8): intrinsics, tree parameters."""

from __future__ import annotations

import numpy as np
import pytest

from ocular_skill.types import CameraIntrinsics


@pytest.mark.parametrize("field", ["fx", "fy", "cx", "cy"])
@pytest.mark.parametrize("bad", [float("inf"), -float("inf"), float("nan"), 1e300])
def test_intrinsics_refuse_non_finite_values(field, bad):
    good = {"fx": 525.0, "fy": 525.0, "cx": 319.5, "cy": 239.5}
    with pytest.raises(ValueError, match="camera intrinsics"):
        CameraIntrinsics(**{**good, field: bad}, width=640, height=480)
    k = np.array([[525.0, 0, 319.5], [0, 525.0, 239.5], [0, 0, 1]])
    k[{"fx": (0, 0), "fy": (1, 1), "cx": (0, 2), "cy": (1, 2)}[field]] = bad
    with pytest.raises(ValueError, match="camera intrinsics"):
        CameraIntrinsics.from_matrix(k, 640, 480)
