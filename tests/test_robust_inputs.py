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


NUMERIC_PARAMS = [("Descriptors3D", "rate_hz"), ("FrameIntake", "max_age"), ("LearningCycle", "views"),
                  ("LearningCycle", "view_interval"), ("LearningCycle", "timeout"), ("Recognise", "max_gap"),
                  ("Retry", "num_failures"), ("Repeat", "num_success"), ("Timeout", "duration"), ("Timer", "duration"),
                  ("TickCounter", "duration")]


@pytest.mark.parametrize(("type_name", "param"), NUMERIC_PARAMS)
@pytest.mark.parametrize("bad", [".nan", ".inf", "-.inf", "1.0e+23"])
def test_tree_params_refuse_nan_infinity_and_absurd_magnitudes(type_name, param, bad, tmp_path):
    from ocular_skill.behaviours.base import OcularContext
    from ocular_skill.clock import ManualClock
    from ocular_skill.tree.loader import load_tree
    from ocular_skill.tree.registry import REGISTRY
    from ocular_skill.yamlsupport import YamlError

    kind = REGISTRY.get(type_name).kind
    child = {"decorator": "\n  child: {type: Success}", "composite": "\n  children: [{type: Success}]"}.get(kind, "")
    path = tmp_path / "t.yaml"
    path.write_text(f"root:\n  type: {type_name}\n  params:\n    {param}: {bad}{child}\n")
    with pytest.raises(YamlError) as err:
        load_tree(path, OcularContext(clock=ManualClock()))
    assert (err.value.line, err.value.column) == (4, 5), str(err.value)
    assert f"{type_name}.{param}" in err.value.message


def test_config_refuses_absurd_magnitudes(tmp_path):
    from ocular_skill.config import load_config
    from ocular_skill.yamlsupport import YamlError

    path = tmp_path / "c.yaml"
    path.write_text("vote:\n  window: 1.0e+23\n")
    with pytest.raises(YamlError, match="out of range") as err:
        load_config(path)
    assert err.value.line == 2
