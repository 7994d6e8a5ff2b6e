"""The factor registry: every level of every factor is a runnable agent under every preset."""

from __future__ import annotations

import itertools

import pytest

from rlpd_cli import specs
from rlpd_cli.ablations import FACTORS, factor_table, factor_variants, get_factor
from rlpd_cli.agents.config import SAC_FAMILY_ALGOS
from rlpd_cli.errors import SuiteError

PRESETS = [None, "antmaze", "locomotion", "adroit", "dmc_pixels"]


def _resolve(preset: str | None, overrides: dict, algo: str | None = None) -> specs.AgentConfig:
    base: dict = {} if preset is None else {"preset": preset}
    if algo is not None:
        base["algo"] = algo
    return specs.resolve_agent([base], specs.split_variant(overrides)[0], {})  # a level's budget: is not the agent's


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("name", list(FACTORS))
def test_every_level_resolves_under_every_preset(name: str, preset: str | None) -> None:
    variants = factor_variants([name], {name: list(FACTORS[name].levels)})
    assert len(variants) == len(FACTORS[name].levels)
    for overrides, levels in variants.values():
        agent = _resolve(preset, overrides)
        for field, value in FACTORS[name].levels[levels[name]].items():
            if field == "budget":  # a budget level (warmup): its fields are Budget fields
                assert specs.Budget(**value).model_dump(include=set(value)) == value, (name, levels)
            else:
                assert getattr(agent, field) == value, (name, levels, field)


@pytest.mark.parametrize("algo", list(SAC_FAMILY_ALGOS))
def test_every_level_resolves_under_every_algo(algo: str) -> None:
    for factor in FACTORS.values():
        for overrides in factor.levels.values():
            _resolve("antmaze", overrides, algo)
            _resolve("locomotion", overrides, algo)


def test_levels_change_the_named_fields() -> None:
    assert _resolve(None, factor_variants(["layernorm"])["layernorm=off"][0]).critic_layer_norm is False
    assert _resolve("locomotion", factor_variants(["cdq"])["cdq=off"][0]).num_min_qs == 1
    assert _resolve("antmaze", factor_variants(["cdq"])["cdq=on"][0]).num_min_qs == 2
    assert _resolve(None, factor_variants(["entropy"])["entropy=off"][0]).backup_entropy is False
    assert _resolve("locomotion", factor_variants(["depth"])["depth=3"][0]).num_layers == 3
    sampled = _resolve(None, factor_variants(["sampling"])["sampling=0.25"][0])
    assert (sampled.buffer, sampled.offline_ratio, sampled.offline_batch_size) == ("symmetric", 0.25, 64)
    assert _resolve(None, factor_variants(["sampling"])["sampling=0"][0]).uses_offline_data is False
    assert _resolve(None, factor_variants(["utd"])["utd=5"][0]).utd == 5
    assert _resolve(None, factor_variants(["buffer"])["buffer=initialize"][0]).buffer == "initialize"


def test_ensemble_of_two_keeps_the_domains_cdq_choice() -> None:
    two = factor_variants(["ensemble"])["ensemble=2"][0]
    assert _resolve("antmaze", two).num_min_qs == 1  # Table 2: no CDQ on AntMaze
    assert _resolve("locomotion", two).num_min_qs == 2
    assert _resolve("dmc_pixels", two).ensemble_size == 2


def test_regularization_arms_follow_the_paper() -> None:
    arms = {k: _resolve("adroit", v[0]) for k, v in factor_variants(["regularization"]).items()}
    ens, drop, wd = arms["regularization=ensemble"], arms["regularization=dropout"], arms["regularization=weight_decay"]
    assert (ens.ensemble_size, ens.critic_dropout, ens.critic_weight_decay) == (10, 0.0, 0.0)
    assert (drop.ensemble_size, drop.critic_dropout, drop.critic_layer_norm) == (2, 0.01, True)
    assert (wd.ensemble_size, wd.critic_weight_decay, wd.critic_dropout) == (2, 0.01, 0.0)
    # DroQ needs LayerNorm: the dropout arm must stay valid on top of a LayerNorm-free algo.
    assert _resolve(None, factor_variants(["regularization"])["regularization=dropout"][0], "sac").critic_layer_norm


def test_grid_over_three_factors_names_every_combination() -> None:
    variants = factor_variants(["cdq", "entropy", "depth"])
    assert len(variants) == 8
    assert "cdq=on,entropy=off,depth=3" in variants
    overrides, levels = variants["cdq=on,entropy=off,depth=3"]
    assert overrides == {"num_min_qs": 2, "backup_entropy": False, "num_layers": 3}
    assert levels == {"cdq": "on", "entropy": "off", "depth": "3"}
    assert all("/" not in name for name in variants)
    for preset, (ov, _) in itertools.product(PRESETS, variants.values()):
        _resolve(preset, ov)


def test_levels_option_selects_and_normalizes_labels() -> None:
    variants = factor_variants(["sampling", "utd"], {"sampling": ["1", "0.5"], "utd": ["20"]})
    assert list(variants) == ["sampling=1.0,utd=20", "sampling=0.5,utd=20"]
    assert list(factor_variants(["layernorm"], {"layernorm": ["OFF"]})) == ["layernorm=off"]


def test_unknown_factor_suggests_a_close_match() -> None:
    with pytest.raises(SuiteError) as err:
        get_factor("layernrom")
    assert "layernorm" in str(err.value)


def test_unknown_level_lists_valid_levels() -> None:
    with pytest.raises(SuiteError) as err:
        factor_variants(["utd"], {"utd": ["3"]})
    assert "1, 5, 10, 20" in str(err.value)


def test_levels_for_a_factor_not_ablated_is_an_error() -> None:
    with pytest.raises(SuiteError, match="not being ablated"):
        factor_variants(["cdq"], {"utd": ["1"]})


def test_factors_that_set_the_same_field_cannot_be_crossed() -> None:
    with pytest.raises(SuiteError, match="ensemble_size"):
        factor_variants(["ensemble", "regularization"])
    with pytest.raises(SuiteError, match="buffer"):
        factor_variants(["sampling", "buffer"])


def test_factor_table_has_a_row_per_factor_with_paper_figure() -> None:
    rows = factor_table()
    assert [r["name"] for r in rows] == list(FACTORS)
    by_name = {r["name"]: r for r in rows}
    assert by_name["layernorm"]["paper"].startswith("Fig. 7")
    assert by_name["regularization"]["paper"] == "Fig. 9"
    assert "critic_layer_norm=false" in by_name["layernorm"]["changes"]
    assert all(r["description"] and r["levels"] for r in rows)


def test_default_levels_are_levels() -> None:
    for f in FACTORS.values():
        assert set(f.default_levels) <= set(f.levels), f.name
        assert set(f.fields) - {"budget"} <= set(specs.AgentConfig.model_fields), f.name
        for level in f.levels.values():
            assert set(level.get("budget", {})) <= set(specs.Budget.model_fields), f.name
