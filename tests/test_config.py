"""Config dataclasses, config/ocular.yaml and the marked YAML loader."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from ocular_skill.clock import ManualClock, MonotonicClock
from ocular_skill.config import DEFAULT_CONFIG_FILE, OcularConfig, load_config
from ocular_skill.yamlsupport import YamlError, coerce, loads_marked

REPO = Path(__file__).resolve().parent.parent


def _leaves(cfg: object, prefix: str = "") -> dict[str, object]:
    out = {}
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if dataclasses.is_dataclass(value):
            out.update(_leaves(value, f"{prefix}{f.name}."))
        else:
            out[f"{prefix}{f.name}"] = value
    return out


def test_shipped_yaml_mirrors_every_default():
    """config/ocular.yaml names every tunable, with the dataclass default (regenerate with scripts/)."""
    assert DEFAULT_CONFIG_FILE == REPO / "config" / "ocular.yaml"
    loaded = load_config(DEFAULT_CONFIG_FILE)
    assert loaded == OcularConfig()
    text = DEFAULT_CONFIG_FILE.read_text()
    for key in _leaves(OcularConfig()):
        section, name = key.split(".")
        assert f"\n  {name}:" in text.split(f"\n{section}:")[1].split("\n\n")[0], key


def test_partial_config_keeps_other_defaults(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("learning:\n  views: 10\n  view_interval: 2\n")
    cfg = load_config(p)
    assert cfg.learning.views == 10
    assert cfg.learning.view_interval == 2.0 and isinstance(cfg.learning.view_interval, float)
    assert cfg.roi == OcularConfig().roi


def test_unknown_key_names_file_line_and_suggests(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("roi:\n  voxel_size: 0.02\n  half_sise: [0.1, 0.1, 0.1]\n")
    with pytest.raises(YamlError) as err:
        load_config(p)
    msg = str(err.value)
    assert f"{p}:3:3" in msg and "config.roi.half_sise" in msg and "did you mean 'half_size'" in msg


def test_ill_typed_value_is_rejected_with_position(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("vote:\n  window: thirty\n")
    with pytest.raises(YamlError, match=r"c\.yaml:2:3: config\.vote\.window: expected an integer") as err:
        load_config(p)
    assert "thirty" in str(err.value)


def test_literal_and_invariants_are_checked(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("shape:\n  descriptor: shot\n")
    with pytest.raises(YamlError, match="expected one of 'pfh', 'fpfh'"):
        load_config(p)
    p.write_text("roi:\n  half_size: [0.1, -0.1, 0.05]\n")
    with pytest.raises(YamlError, match="half_size must be positive"):
        load_config(p)


def test_yaml_syntax_error_and_duplicate_key_are_located():
    with pytest.raises(YamlError, match=r"x\.yaml:3:1: invalid YAML"):
        loads_marked("a: 1\nb: [1, 2\n", "x.yaml")
    with pytest.raises(YamlError, match=r"x\.yaml:2:1: duplicate key 'a'"):
        loads_marked("a: 1\na: 2\n", "x.yaml")


def test_safe_load_refuses_python_tags():
    with pytest.raises(YamlError):
        loads_marked("x: !!python/object/apply:os.system ['true']\n", "x.yaml")


def test_coerce_is_safe():
    assert coerce(3, float, "x") == 3.0
    assert coerce([1, 2, 3], tuple[float, float, float], "x") == (1.0, 2.0, 3.0)
    for bad, tp in [("3", float), (True, int), (2.5, int), (1, bool), ([1, 2], tuple[float, float, float])]:
        with pytest.raises(ValueError):
            coerce(bad, tp, "x")


def test_clocks():
    c = ManualClock(5.0)
    c.advance(0.5)
    assert c.now() == 5.5
    with pytest.raises(ValueError, match="back in time"):
        c.set(1.0)
    m = MonotonicClock()
    assert m.now() <= m.now()


# -- every field is range-checked at load time (issue 8, item 5) ----------------------------------------------
BAD_VALUES = [
    ("orb", "scale_factor", "1.0"), ("orb", "nlevels", "0"), ("orb", "nfeatures", "-5"),
    ("orb", "nfeatures", "2147483647"), ("orb", "patch_size", "0"), ("orb", "scale_factor", "10.0"),
    ("colour", "hue_bins", "0"), ("colour", "saturation_bins", "300"), ("intake", "max_age", ".nan"),
    ("intake", "max_age", "-1.0"), ("roi", "crop_min_side", "100000"), ("matching", "lsh_key_size", "0"),
    ("matching", "lsh_key_size", "64"), ("learning", "name_prefix", "a/b"), ("learning", "name_prefix", "../x"),
    ("matching", "ratio", ".nan"), ("matching", "max_hamming", "-1"), ("roi", "voxel_size", "1.0e-30"),
    ("shape", "max_neighbours", "100000000"), ("learning", "views", "0"), ("recognition", "publish_period", ".inf"),
    ("intake", "max_skeleton_age", ".nan"), ("store", "directory", '""'), ("roi", "min_hand_confidence", "2.0"),
]


@pytest.mark.parametrize(("section", "key", "value"), BAD_VALUES)
def test_a_value_that_would_break_every_tick_is_refused_at_its_line(section, key, value, tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text(f"# mine\n{section}:\n  {key}: {value}\n")
    with pytest.raises(YamlError) as err:
        load_config(p)
    e = err.value
    assert (e.file, e.line, e.column) == (str(p), 3, 3), str(e)
    assert f"{section}.{key}" in e.message


def test_tree_check_names_the_bad_config_value(tmp_path, capsys):
    from ocular_skill import cli

    p = tmp_path / "c.yaml"
    p.write_text("orb:\n  nfeatures: 100\n  scale_factor: 1.0\n")
    assert cli.main(["tree", "check", str(REPO / "trees" / "ocular.yaml"), "--config", str(p)]) == 2
    assert f"{p}:3:3: config.orb: orb.scale_factor must be" in capsys.readouterr().err


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_every_number_refuses_nan_and_infinity(bad):
    """Every float field (YAML's ``.nan`` / ``.inf`` reach only those: an int field refuses a non-integer)."""
    for key, default in _leaves(OcularConfig()).items():
        section, name = key.split(".")
        if not isinstance(default, float | tuple) or (isinstance(default, tuple) and not isinstance(default[0], float)):
            continue
        value = tuple(bad for _ in default) if isinstance(default, tuple) else bad
        sub = getattr(OcularConfig(), section)
        with pytest.raises(ValueError, match=name):
            dataclasses.replace(sub, **{name: value})


def test_cross_field_checks():
    with pytest.raises(ValueError, match="no cycle could ever finish"):
        dataclasses.replace(OcularConfig().learning, views=10, view_interval=5.0, timeout=30.0)
    with pytest.raises(ValueError, match="no view could ever be taken"):
        OcularConfig(learning=dataclasses.replace(OcularConfig().learning, min_keypoints=300))
    with pytest.raises(ValueError, match="below a pixel"):
        dataclasses.replace(OcularConfig().orb, scale_factor=2.0, nlevels=10)


def test_the_library_limits_are_the_real_ones():
    """The ORB and LSH limits are where OpenCV starts refusing: the largest accepted values still work."""
    import cv2
    import numpy as np

    from ocular_skill.perception.features2d import extract_orb

    crop = (np.random.default_rng(0).random((128, 128, 3)) * 255).astype(np.uint8)
    orb = OcularConfig().orb
    for edge in (dict(scale_factor=1.0001), dict(patch_size=2), dict(nlevels=1), dict(nfeatures=10_000),
                 dict(scale_factor=2.0, nlevels=7)):
        extract_orb(crop, None, dataclasses.replace(orb, **edge))
    train = np.random.default_rng(1).integers(0, 256, (200, 32), dtype=np.uint8)
    for key_size in (1, 32):
        m = cv2.FlannBasedMatcher(dict(algorithm=6, table_number=1, key_size=key_size, multi_probe_level=0), {})
        m.add([train])
        m.train()
    with pytest.raises(cv2.error):
        m = cv2.FlannBasedMatcher(dict(algorithm=6, table_number=1, key_size=33, multi_probe_level=0), {})
        m.add([train])
        m.train()
    with pytest.raises(cv2.error):
        cv2.ORB_create(scaleFactor=1.0)
