"""A bag replayed through ``ocular_skill.testing.replay`` is read as ``ocular replay --config`` reads it: the
config's ``sync`` section and ``skeleton.source`` (one code path, ``BagReader.for_config``)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ocular_skill.bag.common import BagError
from ocular_skill.bag.reader import BagReader
from ocular_skill.bag.writer import BagWriter
from ocular_skill.cli import main
from ocular_skill.clock import ManualClock
from ocular_skill.config import OcularConfig, SyncConfig
from ocular_skill.sources import LatestFrameSource, with_skeleton_source
from ocular_skill.testing import replay
from ocular_skill.tree.subtree import create_subtree
from ocular_skill.types import CameraIntrinsics

W, H = 64, 48
K = CameraIntrinsics(fx=60.0, fy=61.0, cx=31.5, cy=23.5, width=W, height=H)


def write_bag(path, *, depth_lag: float = 0.0, skeletons: bool = True) -> None:
    rng = np.random.default_rng(0)
    color = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    depth = rng.uniform(0.4, 4.0, (H, W)).astype(np.float32)
    with BagWriter(path) as w:
        for i in range(4):
            s = 1.0 + i / 10
            w.write_color(color, s)
            w.write_depth(depth, s + depth_lag)
            w.write_camera_info(K, s)
            if skeletons:
                w.write_skeletons([], s)


def wide_sync() -> OcularConfig:
    return dataclasses.replace(OcularConfig(), sync=SyncConfig(pair_tolerance=0.035))


def test_the_sync_section_pairs_the_bags_images_in_the_testing_api_as_in_the_cli(tmp_path, capsys):
    bag = tmp_path / "bag"
    write_bag(bag, depth_lag=0.03)  # depth 30 ms after its colour: beyond the default 20 ms
    with pytest.raises(BagError, match="no frame could be read"):
        replay(bag)
    assert replay(bag, config=wide_sync()).frames == 4
    built = create_subtree(wide_sync(), clock=ManualClock(), source=LatestFrameSource())
    assert replay(bag, built).frames == 4  # a built tree's bag is read with its own config
    (tmp_path / "sync.yaml").write_text("sync:\n  pair_tolerance: 0.035\n")
    assert main(["replay", str(bag), "--quiet", "--config", str(tmp_path / "sync.yaml")]) == 0
    assert "Replayed 4 frames" in capsys.readouterr().out


def test_a_depth_skeleton_config_replays_a_bag_without_a_skeleton_topic(tmp_path, capsys):
    bag = tmp_path / "bag"
    write_bag(bag, skeletons=False)
    with pytest.raises(BagError, match="no skeleton"):
        replay(bag)
    for source in ("depth", "auto"):
        assert replay(bag, config=with_skeleton_source(OcularConfig(), source)).frames == 4
        assert main(["replay", str(bag), "--quiet", "--skeleton", source]) == 0
        assert "Replayed 4 frames" in capsys.readouterr().out
    with pytest.raises(BagError, match="no skeleton"):  # an explicit option wins over the config's
        BagReader.for_config(bag, with_skeleton_source(OcularConfig(), "depth"), require_skeleton=True)
