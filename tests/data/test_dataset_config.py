"""Split configs: every shipped YAML loads, unknown keys are named, splits never share buildings."""

from __future__ import annotations

import pytest
import yaml

from omnideep.data.config import DatasetConfig, building_seed, load_config, sequence_seed

SPLITS = ("tiny", "train", "val", "test", "shift")


@pytest.fixture(scope="module")
def configs(repo_root):
    return {name: load_config(repo_root / "configs" / "data" / f"{name}.yaml") for name in SPLITS}


def test_every_split_config_loads_with_its_own_name(configs):
    for name, config in configs.items():
        assert config.name == name
        assert config.to_dict()["name"] == name


def test_a_config_round_trips_through_its_dict(configs):
    """The manifest stores ``config.to_dict()``: it must read back to the same config."""
    for config in configs.values():
        assert DatasetConfig.from_dict(config.to_dict()) == config


def test_tiny_is_tiny(configs):
    tiny = configs["tiny"]
    assert 8 <= tiny.frames <= 16 and tiny.num_buildings == 2 and tiny.num_shards >= 2


def test_shift_differs_in_styles_mirror_resolution_and_camera_height(configs):
    from omnideep.sim.appearance import HELD_OUT_STYLES, TRAIN_STYLES

    train, shift = configs["train"], configs["shift"]
    assert set(train.styles) <= set(TRAIN_STYLES) and set(shift.styles) <= set(HELD_OUT_STYLES)
    for name in ("val", "test"):
        assert configs[name].styles == train.styles and configs[name].rig == train.rig
    assert shift.rig.camera.xi != train.rig.camera.xi
    assert (shift.rig.camera.width, shift.rig.camera.height) != (train.rig.camera.width, train.rig.camera.height)
    assert shift.rig.camera_height != train.rig.camera_height


def test_splits_share_no_building_even_with_equal_seeds(configs):
    seeds = {name: {building_seed(c, k) for k in range(c.num_buildings)} for name, c in configs.items()}
    names = list(seeds)
    for i, a in enumerate(names):
        assert len(seeds[a]) == configs[a].num_buildings
        for b in names[i + 1 :]:
            assert not seeds[a] & seeds[b], (a, b)


def test_sequence_seeds_differ_by_building_sequence_and_seed(configs):
    tiny = configs["tiny"]
    states = {
        tuple(sequence_seed(c, b, s).generate_state(2))
        for c in (tiny, tiny.with_overrides(seed=1))
        for b in range(2)
        for s in range(2)
    }
    assert len(states) == 8


@pytest.mark.parametrize(
    ("patch", "key"),
    [
        ({"framez": 3}, "framez"),
        ({"rig": {"camera_heigth": 1.0}}, "camera_heigth"),
        ({"building": {"corridor_widht": [1.5, 2.0]}}, "corridor_widht"),
        ({"trajectory": {"speed": 0.4}}, "speed"),
    ],
)
def test_unknown_keys_are_rejected_naming_the_key_and_file(repo_root, tmp_path, patch, key):
    data = yaml.safe_load((repo_root / "configs" / "data" / "tiny.yaml").read_text())
    for k, v in patch.items():
        data[k] = {**data[k], **v} if isinstance(v, dict) else v
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ValueError, match=key) as exc:
        load_config(path)
    assert "bad.yaml" in str(exc.value)


def test_bad_values_are_rejected(repo_root):
    tiny = yaml.safe_load((repo_root / "configs" / "data" / "tiny.yaml").read_text())
    with pytest.raises(ValueError, match="unknown style"):
        DatasetConfig.from_dict({**tiny, "styles": ["office", "castle"]})
    with pytest.raises(ValueError, match="shard_size"):
        DatasetConfig.from_dict({**tiny, "shard_size": 0})
    with pytest.raises(TypeError, match="frames"):
        DatasetConfig.from_dict({**tiny, "frames": "many"})


def test_overrides_replace_seed_and_frames_only(configs):
    tiny = configs["tiny"]
    other = tiny.with_overrides(seed=7, frames=5)
    assert (other.seed, other.frames) == (7, 5) and other.rig == tiny.rig
    assert tiny.with_overrides() is tiny
