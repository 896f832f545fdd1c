"""Where the network lives (codesign_core/policy/device.py): auto, cpu, cuda, and cuda refused without one."""

from __future__ import annotations

import pytest

from codesign_core.config import TrainingConfig
from codesign_core.policy import device


def test_auto_takes_cuda_only_when_there_is_one(monkeypatch):
    monkeypatch.setattr(device, "cuda_available", lambda: False)
    assert device.resolve_device("auto") == "cpu" and device.resolve_device("cpu") == "cpu"
    with pytest.raises(ValueError, match="no CUDA device") as error:
        device.resolve_device("cuda")
    assert "\n" not in str(error.value)
    monkeypatch.setattr(device, "cuda_available", lambda: True)
    assert device.resolve_device("auto") == "cuda" and device.resolve_device("cuda") == "cuda"
    assert device.resolve_device("cpu") == "cpu"
    with pytest.raises(ValueError, match="choose from auto, cpu, cuda"):
        device.resolve_device("tpu")


def test_the_training_model_is_built_on_the_resolved_device(monkeypatch):
    from codesign_core.learning.training import make_model

    settings = TrainingConfig(n_tasks=6, n_uavs=2, ppo={"n_envs": 2, "n_steps": 8, "batch_size": 8},
                              network={"width": 16})
    model = make_model(settings, None, (9.4, 33.0, 3), env_seed=0)
    assert model.device.type == "cpu" and next(model.policy.parameters()).device.type == "cpu"
    monkeypatch.setattr(device, "cuda_available", lambda: False)
    with pytest.raises(ValueError, match="no CUDA device"):
        make_model(settings.updated({"execution": {"device": "cuda"}}), None, (9.4, 33.0, 3), env_seed=0)
    with pytest.raises(ValueError):
        TrainingConfig(execution={"device": "gpu"})


@pytest.mark.parametrize("command", ["train", "evaluate", "run", "run-config"])
def test_cuda_on_a_machine_without_it_is_one_line_exit_2_and_writes_nothing(command, tmp_path, monkeypatch, capsys):
    from codesign_cli.app import main
    from tests.helpers import assert_refused, snapshot

    monkeypatch.setattr(device, "cuda_available", lambda: False)  # whatever this machine has
    out = str(tmp_path / "out")
    config = tmp_path / "device.yaml"
    config.write_text("training:\n  device: cuda\n")
    argv = {"train": ["train", "--preset", "smoke", "--out", out, "--device", "cuda"],
            "evaluate": ["evaluate", "--policy", "nearest", "--talents", "fixed:10,23,4", "--scales", "20x2",
                         "--episodes", "2", "--out", out, "--device", "cuda"],
            "run": ["run", "--preset", "smoke", "--out", out, "--device", "cuda"],
            "run-config": ["run", "--preset", "smoke", "--config", str(config), "--out", out]}[command]
    before = snapshot(tmp_path)
    code = main(argv)
    assert_refused(code, capsys, "PyTorch sees no CUDA device", tmp_path, before)


def test_the_device_option_reaches_the_configuration(monkeypatch):
    from codesign_cli import inputs as command_inputs
    from codesign_core.config import resolve_config

    monkeypatch.setattr(device, "cuda_available", lambda: True)
    cfg = resolve_config("smoke", None, {"training": {"execution": {"device": "cuda"}},
                                         "evaluation": {"device": "cpu"}})
    assert command_inputs.check_devices(cfg) is cfg
    assert resolve_config("smoke").training.execution.device == "auto" == resolve_config("smoke").evaluation.device
