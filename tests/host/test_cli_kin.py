"""`tdcr kin`: the JSON contract of fk / ik / workspace, and one-line errors for bad input."""

from __future__ import annotations

import json
import math
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from tdcr.cli import main


def run(capsys, *argv):
    code = main(["kin", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def run_json(capsys, *argv):
    code, out, err = run(capsys, *argv, "--json")
    assert code == 0, err
    return json.loads(out)


def _check_contract(report, segments, actuators):
    assert len(report["arcs"]) == segments
    assert all(set(arc) == {"s", "kappa", "phi"} for arc in report["arcs"])
    assert len(report["cables"]) == actuators
    assert len(report["tip"]["position"]) == 3
    rotation = np.array(report["tip"]["rotation"])
    assert rotation.shape == (3, 3)
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-12)


def test_fk_from_arc_is_the_seed_planar_bend(capsys):
    report = run_json(capsys, "fk", "--arc", "0.22,7.142857142857143,0")
    _check_contract(report, 1, 3)
    assert report["tip"]["position"] == pytest.approx([0.14 * (1 - math.cos(0.22 / 0.14)), 0, 0.14 * math.sin(0.22 / 0.14)], abs=1e-12)
    assert report["within_limits"] is True
    assert report["arcs"][0] == pytest.approx({"s": 0.22, "kappa": 1 / 0.14, "phi": 0.0})


def test_fk_cables_round_trip_on_two_segments(capsys):
    forward = run_json(capsys, "fk", "--robot", "extended", "--arc", "0.22,3,0.5", "--arc", "0.22,5,-2.5")
    _check_contract(forward, 2, 6)
    cables = ",".join(repr(c) for c in forward["cables"])
    back = run_json(capsys, "fk", "--robot", "extended", "--cables", cables)
    np.testing.assert_allclose(back["tip"]["position"], forward["tip"]["position"], atol=1e-12)
    assert [a["kappa"] for a in back["arcs"]] == pytest.approx([3.0, 5.0], rel=1e-10)
    assert [a["phi"] for a in back["arcs"]] == pytest.approx([0.5, -2.5], abs=1e-10)


def test_fk_reports_limits_it_breaks(capsys):
    report = run_json(capsys, "fk", "--cables", "0.1,0.3,0.25")
    assert report["within_limits"] is False and report["violations"]


def test_ik_round_trip_and_unreachable(capsys):
    target = run_json(capsys, "fk", "--robot", "extended", "--arc", "0.22,4,1", "--arc", "0.22,2,-1")["tip"]["position"]
    report = run_json(capsys, "ik", "--robot", "extended", "--position", ",".join(map(repr, target)))
    _check_contract(report, 2, 6)
    assert report["reachable"] is True and report["error_m"] <= 1e-6
    np.testing.assert_allclose(report["tip"]["position"], target, atol=1e-6)

    code, out, err = run(capsys, "ik", "--position", "1,0,0", "--json")
    assert code == 1  # not reached: the nearest pose is printed all the same
    assert err.startswith("tdcr: target not reached") and err.count("\n") == 1
    far = json.loads(out)
    assert far["reachable"] is False
    assert far["error_m"] == pytest.approx(np.linalg.norm(np.array(far["tip"]["position"]) - [1, 0, 0]))
    assert far["within_limits"] is True
    assert all(0 <= x <= 0.150 for x in far["actuator_positions"])


THREE = str(pathlib.Path(__file__).parents[1] / "system" / "three_segments.toml")


def test_ik_position_and_direction_on_three_segments(capsys):
    fk = run_json(capsys, "fk", "--robot", THREE, "--arc", "0.22,3,1", "--arc", "0.22,2,-1", "--arc", "0.22,4,2")
    position, direction = fk["tip"]["position"], fk["tip"]["direction"]
    np.testing.assert_allclose(direction, np.array(fk["tip"]["rotation"])[:, 2], atol=1e-15)
    # Any length: the direction is normalized.
    report = run_json(capsys, "ik", "--robot", THREE, "--position", ",".join(map(repr, position)),
                      "--direction", ",".join(repr(3 * c) for c in direction))
    _check_contract(report, 3, 9)
    assert report["reachable"] is True and report["error_m"] <= 1e-6 and report["angle_error_rad"] <= 1e-6
    np.testing.assert_allclose(report["tip"]["direction"], direction, atol=2e-6)
    np.testing.assert_allclose(report["target"]["direction"], direction, atol=1e-12)
    assert report["exact"] == "position"


def test_ik_direction_only_and_full_rotation(capsys):
    report = run_json(capsys, "ik", "--robot", "extended", "--direction", "0.3,-0.2,0.9")
    assert report["reachable"] is True and report["angle_error_rad"] <= 1e-6
    np.testing.assert_allclose(report["tip"]["direction"], np.array([0.3, -0.2, 0.9]) / np.linalg.norm([0.3, -0.2, 0.9]),
                               atol=1e-6)
    fk = run_json(capsys, "fk", "--robot", THREE, "--arc", "0.22,2,0.5", "--arc", "0.22,3,-2", "--arc", "0.22,1,1")
    rotation = np.array(fk["tip"]["rotation"])
    angle = math.acos((np.trace(rotation) - 1) / 2)
    axis = np.array([rotation[2, 1] - rotation[1, 2], rotation[0, 2] - rotation[2, 0],
                     rotation[1, 0] - rotation[0, 1]]) / (2 * math.sin(angle))
    report = run_json(capsys, "ik", "--robot", THREE, "--position", ",".join(map(repr, fk["tip"]["position"])),
                      "--rotation", ",".join(repr(float(c)) for c in angle * axis))
    assert report["reachable"] is True
    np.testing.assert_allclose(report["tip"]["rotation"], rotation, atol=2e-6)


def test_ik_two_segments_hold_what_exact_says(capsys):
    # 4 DOF for a position and a direction: not both. Each choice holds its part exactly.
    argv = ["ik", "--robot", "extended", "--position", "0.05,0.02,0.4", "--direction", "0,1,1", "--json"]
    code, out, err = run(capsys, *argv)
    held_position = json.loads(out)
    assert code == 1 and "position held" in err
    assert held_position["error_m"] <= 1e-6 and held_position["angle_error_rad"] > 0.01
    code, out, err = run(capsys, *argv, "--exact", "direction")
    held_direction = json.loads(out)
    assert code == 1 and "direction held" in err
    assert held_direction["angle_error_rad"] <= 1e-6 and held_direction["error_m"] > 1e-4


def test_negative_values_are_values_not_options(capsys):
    code, out, _ = run(capsys, "ik", "--position", "-0.1,-0.02,0.18", "--json")
    assert code in (0, 1) and json.loads(out)["target"]["position"] == [-0.1, -0.02, 0.18]
    assert run_json(capsys, "fk", "--arc", "0.22,3,-1.5")["arcs"][0]["phi"] == pytest.approx(-1.5)


def test_text_output_without_json(capsys):
    code, out, _ = run(capsys, "ik", "--position", "0.05,0,0.21")  # off the 1-segment surface
    assert code == 1 and "NOT reachable" in out and "actuator" in out and "tip direction" in out
    code, out, _ = run(capsys, "ik", "--direction", "0.2,0,1")
    assert code == 0 and "reachable; position error" in out


def test_workspace_writes_the_plot_and_prints_extent(capsys, tmp_path):
    out = tmp_path / "ws.png"
    extent = run_json(capsys, "workspace", "--out", str(out), "--samples", "2000")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert extent["max_radius"] == pytest.approx(0.14, abs=0.01)
    code, text, _ = run(capsys, "workspace", "--robot", "extended", "--out", str(out), "--samples", "500")
    assert code == 0 and "max radius" in text


def test_demo_runs_and_writes_its_figure(capsys, tmp_path):
    code, out, _ = run(capsys, "demo", "--out-dir", str(tmp_path))
    assert code == 0
    assert "Seed experiment" in out and "IK round trip" in out
    assert (tmp_path / "kin_demo_planar.png").is_file()


BAD_INPUT = [
    (["fk", "--arc", "0.22,nan,0"], "NaN"),
    (["fk", "--arc", "0.22,abc,0"], "numbers"),
    (["fk", "--arc", "0.22,1"], "expected 3 values"),
    (["fk", "--arc", "0.22,1,0", "--arc", "0.22,1,0"], "one --arc"),
    (["fk", "--arc", "0.3,1,0"], "inextensible"),
    (["fk", "--arc", "0.22,-1,0"], "kappa"),
    (["fk", "--arc", "-0.22,1,0"], "s > 0"),
    (["fk", "--cables", "0.22,0.22"], "expected 3 values"),
    (["fk", "--cables", "0.22,inf,0.22"], "NaN"),
    (["fk", "--cables", "0.22,-0.2,0.22"], "> 0"),
    (["fk", "--cables", "0.01,5,0.01"], "--cables"),
    (["ik", "--position", "0,0"], "expected 3 values"),
    (["ik", "--position", "0,x,0.2"], "numbers"),
    (["ik", "--position", "0,0,0.2", "--tolerance", "-1"], "tolerance"),
    (["ik", "--position", "0,0,0.2", "--angle-tolerance", "0"], "angle-tolerance"),
    (["ik"], "give a target"),
    (["ik", "--direction", "0,0,0"], "must not be zero"),
    (["ik", "--direction", "0,0,1", "--rotation", "0,0,0"], "one of --direction and --rotation"),
    (["ik", "--direction", "0,1"], "expected 3 values"),
    (["fk", "--robot", "/no/such.toml", "--arc", "0.22,1,0"], "no such robot file"),
    (["workspace", "--out", "/no/such/dir/ws.png"], "does not exist"),
]


@pytest.mark.parametrize("argv,fragment", BAD_INPUT, ids=[" ".join(a) for a, _ in BAD_INPUT])
def test_bad_input_exits_nonzero_with_one_line(capsys, argv, fragment):
    code, out, err = run(capsys, *argv)
    assert code != 0
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("tdcr: error: ")
    assert fragment in err


def test_invalid_robot_file_is_one_line_naming_the_key(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[actuator]\nstroke = 0.1\n")
    code, _, err = run(capsys, "fk", "--robot", str(bad), "--arc", "0.22,1,0")
    assert code != 0 and str(bad) in err and "'" in err and err.count("\n") == 1


def test_real_process_exit_code_and_stderr():
    done = subprocess.run(
        [sys.executable, "-m", "tdcr", "kin", "ik", "--position", "nan,0,0.2", "--json"],
        capture_output=True, text=True, check=False,
    )
    assert done.returncode != 0 and done.stdout == ""
    assert len(done.stderr.strip().splitlines()) == 1
