"""The run folder's contract: one configuration per folder; --force removes only the run's own outputs."""

from __future__ import annotations

import pytest

from codesign_core.config import resolve_config
from codesign_core.run_folder import RunFolderError, check_run_folder


def test_same_configuration_and_other_placement_are_accepted(tmp_path):
    cfg = resolve_config("smoke")
    check_run_folder(tmp_path, cfg)  # empty folder
    (tmp_path / "config.yaml").write_text(cfg.to_yaml())
    check_run_folder(tmp_path, cfg)
    elsewhere = resolve_config("smoke", overrides={"execution": {"executor": "ray", "workers": 7},
                                                   "evaluation": {"executor": "threads"},
                                                   "training": {"execution": {"checkpoint_every": 5,
                                                                              "keep_checkpoints": 9}},
                                                   "srta": {"training": {"execution": {"keep_checkpoints": 2}}}})
    check_run_folder(tmp_path, elsewhere)


@pytest.mark.parametrize("overrides, named", [({"seed": 3}, "seed"), ({"training": {"ppo": {"total_decisions": 9}}},
                                                                     "training.ppo.total_decisions")])
def test_other_configuration_is_refused_by_name(tmp_path, overrides, named):
    (tmp_path / "config.yaml").write_text(resolve_config("smoke").to_yaml())
    with pytest.raises(RunFolderError, match=f"another configuration \\({named} differ\\)"):
        check_run_folder(tmp_path, resolve_config("smoke", overrides=overrides))


def test_the_single_robots_training_is_compared_as_it_trains(tmp_path):
    """An ``srta.training`` override equal to what the section inherits changes nothing; one that changes
    the single robot's training is named."""
    (tmp_path / "config.yaml").write_text(resolve_config("smoke").to_yaml())
    same = resolve_config("smoke", overrides={"srta": {"training": {"ppo": {"gae_lambda": 1.0}}}})
    assert same.srta.training == {"ppo": {"gae_lambda": 1.0}}
    check_run_folder(tmp_path, same)
    with pytest.raises(RunFolderError, match=r"another configuration \(srta.training.ppo.gae_lambda differ\)"):
        check_run_folder(tmp_path, resolve_config("smoke",
                                                  overrides={"srta": {"training": {"ppo": {"gae_lambda": 0.9}}}}))


def test_a_run_of_one_case_may_gain_the_other_but_not_lose_one(tmp_path):
    """``cases`` (``codesign run --case``): a case's results do not depend on the other's, so a rerun may add a
    case to the folder; leaving one out would rewrite the run's tables without it, and is refused."""
    single = resolve_config("smoke", overrides={"cases": ["srta"]})
    assert single.cases == ("srta",) and resolve_config("smoke").cases == ("mrta", "srta")
    assert resolve_config("smoke", overrides={"cases": ["srta", "mrta"]}).cases == ("mrta", "srta")  # CASES order
    (tmp_path / "config.yaml").write_text(single.to_yaml())
    check_run_folder(tmp_path, resolve_config("smoke"))
    (tmp_path / "config.yaml").write_text(resolve_config("smoke").to_yaml())
    with pytest.raises(RunFolderError, match=r"another configuration \(cases differ\)"):
        check_run_folder(tmp_path, single)
    # a case's seeds and settings are the same whether the other case runs or not
    both = resolve_config("smoke")
    assert single.case_seed("srta") == both.case_seed("srta")
    assert single.for_case("srta").training == both.for_case("srta").training


def test_unreadable_saved_configuration_is_refused(tmp_path):
    (tmp_path / "config.yaml").write_text("pareto: [runs: 3\n")
    with pytest.raises(RunFolderError, match="unreadable"):
        check_run_folder(tmp_path, resolve_config("smoke"))


def test_a_setting_of_a_stage_the_run_left_off_may_change(tmp_path):
    """A changed default of self-improvement does not refuse a folder whose run did no rounds; once it did
    rounds, the same change is refused."""
    (tmp_path / "config.yaml").write_text(resolve_config("smoke").to_yaml())
    check_run_folder(tmp_path, resolve_config("smoke", overrides={
        "training": {"imitation": {"epochs": 3}, "self_improvement": {"instances": 7}}}))
    with_rounds = resolve_config("smoke", overrides={"training": {"self_improvement": {"rounds": 2}}})
    (tmp_path / "config.yaml").write_text(with_rounds.to_yaml())
    changed = resolve_config("smoke", overrides={"training": {"self_improvement": {"rounds": 2, "instances": 7}}})
    with pytest.raises(RunFolderError, match="training.self_improvement.instances differ"):
        check_run_folder(tmp_path, changed)


def test_inert_settings_follow_the_stages_that_are_off():
    trained = resolve_config("smoke", overrides={"training": {"imitation": {"decisions": 100, "teacher": "nearest"}}})
    assert "training.imitation.ortools_solutions" in trained.inert_settings()
    assert "training.imitation.epochs" not in trained.inert_settings()
    assert "training.imitation.epochs" in resolve_config("smoke").inert_settings()
    assert "evaluation.generalization_episodes" not in trained.inert_settings()  # smoke plays 200x20
    unscaled = resolve_config("smoke", overrides={"evaluation": {"generalization_scales": []}})
    assert "evaluation.generalization_episodes" in unscaled.inert_settings()


def test_a_run_may_add_or_drop_the_same_talents_control_and_train_or_pareto_do_not_read_it(tmp_path):
    from codesign_core.output_folder import EXTENSIBLE, UNREAD

    (tmp_path / "config.yaml").write_text(resolve_config("smoke").to_yaml())
    control = resolve_config("smoke", overrides={"mrta": {"same_talents_baseline": True}})
    with pytest.raises(RunFolderError, match=r"\(mrta.same_talents_baseline differ\)"):
        check_run_folder(tmp_path, control)
    for command in ("run", "train", "pareto"):
        check_run_folder(tmp_path, control, allowed=(*EXTENSIBLE.get(command, ()), *UNREAD.get(command, ())))
    (tmp_path / "config.yaml").write_text(control.to_yaml())
    check_run_folder(tmp_path, resolve_config("smoke"), allowed=EXTENSIBLE["run"])


def test_a_run_folder_written_before_the_training_groups_resumes(tmp_path):
    """A ``config.yaml`` with the flat training section of earlier versions is the same configuration."""
    import yaml

    from codesign_core.config import FLAT_TRAINING_KEYS

    cfg = resolve_config("quick")
    data = cfg.model_dump(mode="json")
    grouped = data["training"]
    data["training"] = {key: grouped[group][name] for key, (group, name) in FLAT_TRAINING_KEYS.items()}
    data["training"] |= {key: grouped[key] for key in ("n_tasks", "n_uavs", "seeds")}
    srta = data["srta"]["training"]  # the single robot's overrides, flat too
    data["srta"]["training"] = {f"{'self_improvement_' if group == 'self_improvement' else ''}{name}": value
                                for group, values in srta.items() for name, value in values.items()}
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    check_run_folder(tmp_path, cfg)
    with pytest.raises(RunFolderError, match=r"training.ppo.n_epochs differ"):
        check_run_folder(tmp_path, resolve_config("quick", overrides={"training": {"ppo": {"n_epochs": 9}}}))
