"""Configs: paper defaults, presets, overrides, validation, the ``ramvo configs`` command."""

from __future__ import annotations

import dataclasses
import json
import re
import warnings

import pytest
from conftest import refused, run_cli

from ramvo.configs import PRESETS, RamvoConfig, field_names, get_config, parse_override
from ramvo.errors import ConfigError

NAMES = ["center-1", "random-1", "glimpses-4", "glimpses-8", "glimpses-12", "random-8", "spread-8",
         "ppo-256", "ppo-512", "ppo-1024", "deepvo", "deepvo-small", "espvo-small", "anchored-256", "demo"]


def test_defaults_are_the_papers_hyper_parameters():
    cfg = RamvoConfig()
    assert (cfg.hidden, cfg.glimpses, cfg.patch, cfg.scales) == (1024, 8, 32, 3)
    assert (cfg.height, cfg.width) == (360, 1200)
    assert (cfg.epochs, cfg.batch_size, cfg.lr, cfg.rl_lr) == (400, 128, 1e-4, 1e-6)
    assert (cfg.policy, cfg.first_location, cfg.rl) == ("learned", "random", "reinforce")
    assert cfg.rot_weight == 1.0 and cfg.ppo_updates == 20


def test_presets():
    assert list(PRESETS) == NAMES
    for name, cfg in PRESETS.items():
        assert cfg.name == name and cfg.describe()
    c = PRESETS["center-1"]
    assert (c.glimpses, c.policy, c.first_location, c.rl) == (1, "center", "center", "none")
    assert c.hidden == 1024
    r = PRESETS["random-1"]
    assert (r.glimpses, r.policy, r.rl) == (1, "random", "none")
    assert [PRESETS[f"glimpses-{t}"].glimpses for t in (4, 8, 12)] == [4, 8, 12]
    assert all(PRESETS[f"glimpses-{t}"].rl == "reinforce" for t in (4, 8, 12))
    assert (PRESETS["random-8"].policy, PRESETS["random-8"].rl) == ("random", "none")
    spread = PRESETS["spread-8"]
    assert (spread.glimpses, spread.policy, spread.first_location, spread.rl) == (8, "spread", "policy", "none")
    for h in (256, 512, 1024):
        p = PRESETS[f"ppo-{h}"]
        assert (p.hidden, p.rl, p.glimpses, p.policy) == (h, "ppo", 8, "learned")
    demo = PRESETS["demo"]
    assert demo.rl != "none" and demo.rl_start_epoch > 0 and demo.hidden <= 256
    assert demo.rl_start_epoch < demo.epochs


def test_overrides_are_typed():
    cfg = get_config("ppo-256", ["epochs=3", "lr=3e-4", "flip_augment=yes", "policy=learned",
                                 "glimpse_norm=0", "grad_clip=2"])
    assert cfg.epochs == 3 and cfg.lr == 3e-4 and cfg.flip_augment is True
    assert cfg.glimpse_norm is False and cfg.grad_clip == 2.0 and isinstance(cfg.grad_clip, float)
    assert cfg.hidden == 256 and cfg.name == "ppo-256"
    for text, value in [("true", True), ("False", False), ("1", True), ("no", False)]:
        assert parse_override(f"flip_augment={text}") == ("flip_augment", value)
    assert get_config("demo") is PRESETS["demo"]


def test_unknown_name_lists_valid_names():
    with pytest.raises(ConfigError) as err:
        get_config("ppo-2048")
    assert "ppo-2048" in str(err.value)
    assert all(name in str(err.value) for name in NAMES)


def test_unknown_key_lists_valid_keys():
    with pytest.raises(ConfigError) as err:
        get_config("demo", ["hiden=3"])
    assert "hiden" in str(err.value)
    assert all(key in str(err.value) for key in field_names())


@pytest.mark.parametrize("override, expected", [
    ("lr=inf", "finite"), ("std_init=nan", "std"), ("hidden=99999999999999999999", "more than"),
    ("patch=100000", "more than"),
])
def test_non_finite_and_oversized_values_are_refused(override, expected):
    with pytest.raises(ConfigError, match=expected):
        get_config("ppo-256", [override])


def test_from_dict_refuses_a_non_mapping():
    with pytest.raises(ConfigError, match="mapping .* got str"):
        RamvoConfig.from_dict("ppo-256")  # type: ignore[arg-type]


@pytest.mark.parametrize("override, expected", [
    ("hidden=1.5", "integer"), ("lr=fast", "number"), ("flip_augment=maybe", "boolean"),
    ("glimpses=", "integer"),
])
def test_bad_value_names_key_value_and_type(override, expected):
    key, _, value = override.partition("=")
    with pytest.raises(ConfigError) as err:
        get_config("demo", [override])
    message = str(err.value)
    assert key in message and repr(value) in message and expected in message


def test_malformed_override():
    with pytest.raises(ConfigError, match="key=value"):
        get_config("demo", ["hidden"])


@pytest.mark.parametrize("changes, match", [
    ({"glimpses": 0}, "glimpses"),
    ({"hidden": 0}, "hidden"),
    ({"policy": "greedy"}, "policy"),
    ({"rl": "a2c"}, "rl"),
    ({"policy": "random", "rl": "ppo"}, "rl=none"),
    ({"policy": "center", "first_location": "center", "rl": "reinforce"}, "rl=none"),
    ({"policy": "center", "rl": "none"}, "first_location=center"),
    ({"glimpses": 1}, "glimpses"),
    ({"std_init": 0.6}, "std_init"),
    ({"patch": 20}, "multiple of 8"),
    ({"scales": 4}, "scales"),
    ({"ppo_clip": 0.0}, "ppo_clip"),
    ({"lr": 0.0}, "lr"),
    ({"hidden": "big"}, "hidden"),
    ({"flip_augment": 1}, "flip_augment"),
    ({"policy": "spread", "rl": "none"}, "first_location=policy"),
    ({"policy": "random", "first_location": "policy", "rl": "none"}, "first_location=policy"),
    ({"anchored": True, "policy": "random", "rl": "none"}, "anchored"),
    ({"rollouts": 0}, "rollouts"),
    ({"predict_rollouts": -1}, "predict_rollouts"),
    ({"photometric_augment": 1.0}, "photometric_augment"),
    ({"skip_augment": 1.5}, "skip_augment"),
    ({"skip_augment": -0.1}, "skip_augment"),
    ({"static_augment": 1.5}, "static_augment"),
    ({"static_augment": -0.1}, "static_augment"),
])
def test_validation(changes, match):
    with pytest.raises(ConfigError, match=match):
        RamvoConfig(**changes)


def test_learned_policy_without_rl_warns():
    with pytest.warns(UserWarning, match="rl=none"):
        get_config("glimpses-8", ["rl=none"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for name in NAMES:
            get_config(name)


def test_dict_round_trip_hash_and_replace():
    cfg = get_config("ppo-512", ["epochs=7"])
    d = json.loads(json.dumps(cfg.to_dict()))
    assert list(d) == field_names()
    assert RamvoConfig.from_dict(d) == cfg
    assert RamvoConfig.from_dict({"hidden": 256}).hidden == 256
    h = cfg.config_hash()
    assert re.fullmatch("[0-9a-f]{8}", h), h
    assert RamvoConfig.from_dict(d).config_hash() == h
    assert cfg.replace(epochs=8).config_hash() != h
    # only the fields that differ from the defaults enter the hash
    assert set(cfg.changed_fields()) == {k for k, v in d.items() if v != RamvoConfig().to_dict()[k]}
    assert "precision" not in cfg.changed_fields()
    assert cfg.replace(precision="bf16").config_hash() != h
    assert RamvoConfig.from_dict(cfg.changed_fields()) == cfg
    assert cfg.replace(epochs=8).epochs == 8 and cfg.epochs == 7
    with pytest.raises(ConfigError, match="valid keys"):
        RamvoConfig.from_dict({**d, "depth": 3})
    with pytest.raises(ConfigError, match="valid keys"):
        cfg.replace(depth=3)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.hidden = 3  # type: ignore[misc]


def test_int_is_accepted_for_float_fields():
    cfg = RamvoConfig(lr=1, rot_weight=2)
    assert cfg.lr == 1.0 and isinstance(cfg.lr, float) and isinstance(cfg.rot_weight, float)


def test_cli_lists_every_preset():
    result = run_cli("configs")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.strip().splitlines()
    assert [line.split()[0] for line in lines] == NAMES
    listed = json.loads(run_cli("configs", "--json").stdout)
    assert list(listed) == NAMES and listed["ppo-256"]["hidden"] == 256


def test_cli_prints_one_config_with_overrides():
    result = run_cli("configs", "demo", "--set", "hidden=128", "--set", "epochs=2", "--json")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert data["hidden"] == 128 and data["epochs"] == 2 and data["name"] == "demo"
    text = run_cli("configs", "ppo-256").stdout
    assert "hidden" in text and "256" in text
    refused(run_cli("configs", "nope"), "configs", "'nope'", "valid names")


def test_deepvo_presets_have_no_attention():
    for name in ("deepvo", "deepvo-small"):
        cfg = PRESETS[name]
        assert (cfg.model, cfg.policy, cfg.rl) == ("deepvo", "center", "none")
    with pytest.raises(ConfigError, match="no attention"):
        get_config("glimpses-8", ["model=deepvo"])


def test_every_field_is_in_one_section_and_configs_prints_them_by_section():
    from ramvo.configs import SECTIONS, RamvoConfig, field_names, section_of

    listed = [f for names in SECTIONS.values() for f in names]
    assert sorted(listed) == sorted(field_names()) and len(listed) == len(set(listed))
    assert section_of("ppo_clip") == "rl" and RamvoConfig().section("prediction") == {
        "predict_rollouts": 1, "predict_seed": 0}
    text = run_cli("configs", "anchored-256").stdout
    headers = [line for line in text.splitlines() if line.startswith("[")]
    assert headers == [f"[{s}]" for s in SECTIONS]
    assert text.index("[rl]") < text.index("\nrollouts ") < text.index("[training]")
