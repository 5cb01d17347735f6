"""The firmware's parameter table on the host: read from params.h and docs/firmware.md, packaged for the wheel, shown by `tdcr param describe`."""

from __future__ import annotations

import math
import pathlib

import pytest

from param_fake import INT32, firmware_param_table
from tdcr import checkout, paramtable
from tdcr.cli import main
from tdcr.errors import UsageError

REPO = pathlib.Path(__file__).resolve().parents[2]


def _doc_rows() -> dict[str, dict[str, str]]:
    return paramtable.parse_doc_table((REPO / "docs" / "firmware.md").read_text())


def test_the_table_is_the_firmwares_as_another_reading_of_params_h_finds_it():
    # param_fake parses params.h with its own regular expressions: two readings must agree.
    theirs = [(name, "int" if kind == INT32 else "float", default, low, high)
              for name, kind, default, low, high in firmware_param_table()]
    ours = [(p.name, p.type, p.default, p.min, p.max) for p in paramtable.table().values()]
    assert ours == theirs and len(ours) == 76


def test_every_parameter_is_documented_and_the_docs_name_no_other():
    table = paramtable.table()
    assert [name for name, doc in table.items() if not doc.meaning] == []
    templates = {paramtable.template_of(name) for name in table} | set(table)
    assert sorted(set(_doc_rows()) - templates) == []  # a documented name the firmware dropped


def test_the_docs_type_flags_and_single_values_agree_with_params_h():
    rows = _doc_rows()
    for name, doc in paramtable.table().items():
        row = rows.get(name) or rows[paramtable.template_of(name)]
        assert row["type"] == doc.type, name
        letters = sorted(row["flags"].split())
        assert letters == sorted(paramtable.FLAG_LETTERS[f] for f in doc.flags), name
        for column, value in (("default", doc.default), ("min", doc.min), ("max", doc.max)):
            cell = row[column]
            if "/" not in cell and "," not in cell:  # rows of several parameters list several values
                assert float(cell) == pytest.approx(value), f"{name} {column}: docs {cell}, params.h {value:g}"


def test_flags_come_from_params_h():
    table = paramtable.table()
    assert table["CTRL_INDEX"].flags == ("reboot", "identity", "disarmed")
    assert table["ACT6_ENC_REV"].flags == ("disarmed",)
    assert table["PID_KP"].flags == ()
    assert table["ACT4_HOME"].meaning.startswith("cable length after homing")


@pytest.mark.parametrize("name, value, reason", [
    ("PID_KP", 0.75, None),
    ("PID_KP", 100.5, "PID_KP takes 0..100: 100.5 is outside"),
    ("WDG_TIMEOUT_MS", 19, "WDG_TIMEOUT_MS takes 20..10000: 19 is outside"),
    ("SEG2_SECTIONS", 3.5, "SEG2_SECTIONS is an integer parameter: 3.5 is not an integer"),
    ("SEG2_SECTIONS", 3.0, None),
    ("SPEED_MAX", math.nan, "SPEED_MAX takes finite numbers only"),
    ("SPEED_MAX", math.inf, "SPEED_MAX takes finite numbers only"),
])
def test_refusal_of_a_value(name, value, reason):
    assert paramtable.lookup(name).refusal(value) == reason


def test_select_by_pattern_in_table_order_and_unknown_names():
    assert [p.name for p in paramtable.select(["ACT?_REV"])] == [f"ACT{n}_REV" for n in range(1, 7)]
    assert [p.name for p in paramtable.select(["seg_index", "SYSID"])] == ["SYSID", "SEG_INDEX"]
    with pytest.raises(UsageError, match=r"no firmware parameter PID_P \(did you mean PID_KP"):
        paramtable.select(["PID_P"])


def test_the_wheels_copy_is_the_same_table(tmp_path, monkeypatch):
    """What host/setup.py writes into the wheel, read back where there is no checkout."""
    text = paramtable.to_json(list(paramtable.table().values()))
    (tmp_path / paramtable.PACKAGED_TABLE).write_text(text)
    expected = paramtable.table()
    monkeypatch.setattr(checkout, "root", lambda: None)
    monkeypatch.setattr(checkout, "packaged", lambda name: tmp_path / name)
    paramtable.table.cache_clear()
    try:
        assert paramtable.table() == expected
        (tmp_path / paramtable.PACKAGED_TABLE).unlink()
        paramtable.table.cache_clear()
        with pytest.raises(paramtable.ParamTableError, match="parameter table cannot be read"):
            paramtable.table()
    finally:
        paramtable.table.cache_clear()


def test_a_changed_params_h_form_is_an_error_not_a_wrong_table():
    with pytest.raises(paramtable.ParamTableError, match="no #define PARAM_TABLE"):
        paramtable.parse_params_h("#define PARAMS 1\n")
    with pytest.raises(paramtable.ParamTableError, match="does not have 6 fields"):
        paramtable.parse_params_h("#define PARAM_TABLE X(A, PARAM_INT32, 0, 1, 2)\n")
    with pytest.raises(paramtable.ParamTableError, match="not a table macro"):
        paramtable.parse_params_h("#define PARAM_TABLE X(A, PARAM_INT32, 0, 1, 0, 2) OTHER(1)\n")


def test_param_describe(capsys):
    assert main(["param", "describe", "SEG_INDEX", "PID_K?"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["NAME", "TYPE", "DEFAULT", "RANGE", "FLAGS", "MEANING"]
    assert lines[1].split()[:6] == ["SEG_INDEX", "int", "255", "0..255", "D", "I"]
    assert [line.split()[0] for line in lines[2:5]] == ["PID_KP", "PID_KI", "PID_KD"]
    assert lines[-1] == "flags: D changes only while disarmed; I identity, kept by a config reset"
    assert main(["param", "describe", "NOPE"]) == 2
    assert "no firmware parameter NOPE" in capsys.readouterr().err
