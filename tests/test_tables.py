"""The shared number and table formats (``ramvo.tables``)."""

from __future__ import annotations

import json
import math

import pytest

from ramvo.tables import (
    finite,
    format_number,
    format_params,
    format_percent,
    markdown_table,
    plural,
    text_table,
)


def test_non_finite_floats_become_none_and_the_rest_is_kept():
    assert [finite(v) for v in (math.nan, math.inf, -math.inf)] == [None, None, None]
    assert finite(1.5) == 1.5 and finite(3) == 3 and finite("x") == "x" and finite(None) is None
    assert json.loads(json.dumps({"a": finite(math.nan)})) == {"a": None}


@pytest.mark.parametrize("value, text", [(1.23456, "1.235"), (None, "-"), (math.nan, "-"), (math.inf, "-"), (2, "2.000")])
def test_numbers_show_missing_and_non_finite_values_as_a_dash(value, text):
    assert format_number(value, ".3f") == text
    assert format_number(None, ".3f", missing="n/a") == "n/a"
    assert format_percent(0.0569, ".1f") == "5.7" and format_percent(None, ".1f") == "-"


@pytest.mark.parametrize("n, text", [(2_965_254, "2.97M"), (493_569_782, "493.57M"), (16_543_494, "16.54M"),
                                     (150_312, "150.3k"), (1_000, "1.0k"), (999, "999"), (0, "0"), (None, "-")])
def test_parameter_counts(n, text):
    assert format_params(n) == text


def test_plural():
    assert (plural(1, "seed"), plural(0, "run"), plural(3, "seed")) == ("1 seed", "0 runs", "3 seeds")


def test_text_table_pads_columns_and_rules_the_header():
    text = text_table(["config", "engine", "lat ms"], [["ppo-256", "onnx", "7.84"], ["deepvo", "torch", "2400.00"]],
                      left=2)
    assert text.splitlines() == [
        "config   engine   lat ms",
        "-------  ------  -------",
        "ppo-256  onnx       7.84",
        "deepvo   torch   2400.00",
    ]


def test_markdown_table_aligns_names_left_and_numbers_right():
    assert markdown_table(["Configuration", "ATE [m]"], [["PPO 256", "**1.500** ± 0.707"]]) == [
        "| Configuration | ATE [m] |",
        "|:---|---:|",
        "| PPO 256 | **1.500** ± 0.707 |",
    ]
