"""The one checkpoint module (training/checkpoint.py): safe loads, atomic saves, the newest
intact checkpoint and config hashes."""

import json
import os
import pickle
import warnings

import pytest
import torch

from warp_spacebot.training.checkpoint import (
    CheckpointError,
    ConfigMismatchError,
    check_run_config,
    config_hash,
    latest_intact,
    load_checkpoint,
    save_checkpoint,
    write_run_config,
)


class _Payload:
    """Runs ``touch <marker>`` when unpickled: what a crafted checkpoint would do."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _crafted(path, marker, via_torch: bool):
    bad = {"actor_state_dict": _Payload(marker)}
    if via_torch:
        torch.save(bad, path)
    else:
        with open(path, "wb") as f:
            pickle.dump(bad, f)


@pytest.mark.parametrize("via_torch", [True, False])
def test_a_crafted_pickle_runs_nothing_and_the_error_names_the_file(tmp_path, via_torch):
    path, marker = tmp_path / "model_7.pt", tmp_path / "PWNED"
    _crafted(path, marker, via_torch)
    with pytest.raises(
        CheckpointError,
        match=r"checkpoint '.*model_7\.pt' cannot be loaded: "
        r"it holds pickled objects",
    ):
        load_checkpoint(path)
    assert not marker.exists()
    # the loaders that used weights_only=False: the expert of HARL, rsl_rl's runner
    from tensordict import TensorDict

    from warp_spacebot.envs import make
    from warp_spacebot.training.harl import build_expert, expert_spec
    from warp_spacebot.training.ppo import TINY, PPOConfig

    env = make("CartPole-v1", num_envs=1)
    obs = TensorDict(env.get_observations(), batch_size=[1])
    with pytest.raises(CheckpointError, match="model_7.pt"):
        build_expert(obs, 1, expert_spec(PPOConfig(**TINY)), checkpoint=str(path))
    from warp_spacebot.training.ppo import make_runner

    runner = make_runner("CartPole-v1", PPOConfig(**TINY))
    with pytest.raises(CheckpointError, match="model_7.pt"):
        runner.load(str(path))
    assert not marker.exists()


def test_save_is_atomic_and_round_trips_what_rsl_rl_saves(tmp_path):
    from warp_spacebot.training.ppo import TINY, PPOConfig, make_runner

    runner = make_runner("Pendulum-v1", PPOConfig(**TINY), log_dir=str(tmp_path / "run"))
    runner.learn(num_learning_iterations=2)
    saved = load_checkpoint(tmp_path / "run" / "model_1.pt")  # rsl_rl's dict, weights only
    assert {"actor_state_dict", "optimizer_state_dict", "iter", "train_seconds"} <= set(saved)
    assert saved["train_seconds"] > 0 and saved["iter"] == 1
    path = tmp_path / "c.pt"
    save_checkpoint(path, {"x": torch.arange(3), "h": [{"a": 1.5}], "t": (0.9, 0.99)})
    with pytest.raises(
        TypeError,
        match=r"payload\['cfg'\] is a .*PPOConfig; allowed in a "
        "checkpoint: tensors",
    ):
        save_checkpoint(path, {"cfg": PPOConfig()})  # configs go to JSON
    assert torch.equal(load_checkpoint(path)["x"], torch.arange(3))  # the old file stayed
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temp file
    with pytest.raises(CheckpointError, match=r"'.*missing\.pt' is not a file"):
        load_checkpoint(tmp_path / "missing.pt")


def test_latest_intact_skips_truncated_and_corrupt_checkpoints(tmp_path):
    for it in (0, 5, 10):
        save_checkpoint(tmp_path / f"model_{it}.pt", {"iter": it})
    data = (tmp_path / "model_10.pt").read_bytes()
    (tmp_path / "model_10.pt").write_bytes(data[: len(data) // 2])  # a disk that filled up
    (tmp_path / "model_12.pt").write_text("not a checkpoint")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        found = latest_intact(tmp_path)
    assert found == tmp_path / "model_5.pt"
    skipped = sorted(str(w.message) for w in caught)
    assert len(skipped) == 2 and "model_10.pt" in skipped[0] and "model_12.pt" in skipped[1]
    assert latest_intact(tmp_path / "nothing") is None


def test_a_run_folder_of_another_config_is_refused(tmp_path):
    config = {"harl": {"algo": "harl", "lr": 1e-3, "system_updates": 3}, "other": [1, 2]}
    assert not check_run_config(tmp_path, config)  # no config yet: a fresh run
    write_run_config(tmp_path, config)
    stored = json.loads((tmp_path / "config.json").read_text())
    assert stored["config_hash"] == config_hash(config)
    assert check_run_config(tmp_path, {"other": (1, 2), "harl": dict(config["harl"])})
    longer = {"harl": {**config["harl"], "system_updates": 9}}
    assert check_run_config(tmp_path, longer, ignore=("harl.system_updates",))
    with pytest.raises(
        ConfigMismatchError,
        match=r"holds a run of another config \(fields "
        r"harl\.lr differ\)",
    ):
        check_run_config(tmp_path, {"harl": {**config["harl"], "lr": 1e-2}})
    (tmp_path / "config.json").write_bytes(b"\xff\xfe{")
    with pytest.raises(CheckpointError, match=r"run config '.*config\.json' cannot be read"):
        check_run_config(tmp_path, config)


def _record_offset(path, suffix: str) -> int:
    """File offset of the first data byte of the zip record whose name ends with ``suffix``."""
    import struct
    import zipfile

    with zipfile.ZipFile(path) as archive:
        info = next(i for i in archive.infolist() if i.filename.endswith(suffix))
    with open(path, "rb") as f:  # the local header: 30 bytes, then its name and extra field
        f.seek(info.header_offset + 26)
        name_len, extra_len = struct.unpack("<HH", f.read(4))
    return info.header_offset + 30 + name_len + extra_len


def _flip(path, offset: int) -> None:
    data = bytearray(path.read_bytes())
    data[offset] ^= 0x5A
    path.write_bytes(bytes(data))


@pytest.mark.parametrize(
    ("record", "at"),
    [("data/0", 123), ("data/1", 0), ("data.pkl", 40)],  # inside a tensor, a second one, the pickle
)
def test_flipped_bytes_in_a_record_are_refused_and_skipped(tmp_path, record, at):
    """torch.load(weights_only=True) takes such a file as intact; the CRC check refuses it,
    and the newest intact checkpoint is the one before."""
    for it in (3, 4):
        save_checkpoint(
            tmp_path / f"model_{it}.pt",
            {"w": torch.arange(256.0) + it, "b": torch.ones(7), "iter": it},
        )
    path = tmp_path / "model_4.pt"
    _flip(path, _record_offset(path, record) + at)
    if record != "data.pkl":  # what happened before: the damage loads without a word
        silent = torch.load(path, weights_only=True)
        assert not (torch.equal(silent["w"], torch.arange(256.0) + 4) and torch.equal(
            silent["b"], torch.ones(7)))  # fmt: skip
    with pytest.raises(CheckpointError, match=r"'.*model_4\.pt' cannot be loaded: it is damaged"):
        load_checkpoint(path)
    with pytest.warns(UserWarning, match=r"skipping checkpoint '.*model_4\.pt'.*CRC-32"):
        assert latest_intact(tmp_path) == tmp_path / "model_3.pt"
    assert torch.equal(load_checkpoint(tmp_path / "model_3.pt")["w"], torch.arange(256.0) + 3)


def test_a_damaged_rsl_rl_checkpoint_is_refused_by_the_runner(tmp_path):
    """A model_<it>.pt written by the runner (rsl_rl's dict) with one flipped weight byte: the
    runner's own load refuses it, a resume falls back to the checkpoint before."""
    from warp_spacebot.training.checkpoint import resume_runner
    from warp_spacebot.training.ppo import TINY, PPOConfig, make_runner

    cfg = PPOConfig(**{**TINY, "save_interval": 1})
    runner = make_runner("Pendulum-v1", cfg, log_dir=str(tmp_path))
    runner.learn(num_learning_iterations=2)
    newest = tmp_path / "model_1.pt"
    with __import__("zipfile").ZipFile(newest) as archive:  # the largest record: a weight
        big = max(archive.infolist(), key=lambda i: i.file_size).filename
    _flip(newest, _record_offset(newest, big) + 17)
    fresh = make_runner("Pendulum-v1", cfg, log_dir=str(tmp_path))
    with pytest.raises(CheckpointError, match="model_1.pt"):
        fresh.load(str(newest))
    with pytest.warns(UserWarning, match=r"model_1\.pt"):
        assert resume_runner(fresh, tmp_path) == 1  # model_0.pt: one iteration done


@pytest.mark.parametrize("cut", [1, 22, "half"])
def test_truncated_checkpoints_are_refused(tmp_path, cut):
    """Truncated by one byte (the end-of-archive record), by the last record's worth, or by
    half: refused with the file named, never loaded."""
    path = tmp_path / "model_2.pt"
    save_checkpoint(path, {"w": torch.arange(64.0)})
    data = path.read_bytes()
    n = len(data) // 2 if cut == "half" else len(data) - cut
    path.write_bytes(data[:n])
    with pytest.raises(CheckpointError, match=r"'.*model_2\.pt' cannot be loaded: it is truncated"):
        load_checkpoint(path)


def test_a_legacy_format_checkpoint_cannot_be_verified_and_is_refused(tmp_path):
    path = tmp_path / "old.pt"
    torch.save({"w": torch.ones(3)}, path, _use_new_zipfile_serialization=False)
    assert torch.equal(torch.load(path, weights_only=True)["w"], torch.ones(3))
    with pytest.raises(CheckpointError, match=r"'.*old\.pt' cannot be verified: .*legacy"):
        load_checkpoint(path)
