"""The sim's plant log as tests read it (tdcr.sim.read_plant_log): parsing, a line still being
written, and the questions the safety tests ask of it."""

import pytest

from tdcr import sim

HEADER = ("# tdcr-sim plant log: controller time us, true output position mm per channel ...\n"
          "time_us,out0_mm,out1_mm,out2_mm,duty0,duty1,duty2\n")


def write_log(path, rows, partial=""):
    path.write_text(HEADER + "".join(",".join(str(v) for v in row) + "\n" for row in rows) + partial)
    return path


def test_parses_positions_and_duties_and_leaves_out_a_partial_last_line(tmp_path):
    rows = [(1000 * k, 75.0 + 0.01 * k, 75.0, 75.0 - 0.02 * k, 0.5 if 2 <= k < 6 else 0.0, 0, 0)
            for k in range(10)]
    log = sim.read_plant_log(write_log(tmp_path / "p.csv", rows, partial="10000,75.1,7"))
    assert log.time_us.shape == (10,) and log.output_mm.shape == (10, 3) and log.duty.shape == (10, 3)
    assert log.at(4500)[0] == pytest.approx(75.04)
    assert log.first_driven_us(0) == 2000 and log.last_driven_us() == 5000
    assert log.max_change(3000) == pytest.approx([0.06, 0.0, 0.12])
    assert log.between(2000, 4000).time_us.tolist() == [2000, 3000, 4000]
    with pytest.raises(sim.SimError, match="starts at"):
        log.at(-1)


def test_an_empty_log_and_a_file_that_is_none(tmp_path):
    empty = sim.read_plant_log(write_log(tmp_path / "e.csv", []))
    assert len(empty.time_us) == 0 and empty.last_driven_us() is None
    (tmp_path / "x.csv").write_text("hello\n")
    with pytest.raises(sim.SimError, match="not a plant log"):
        sim.read_plant_log(tmp_path / "x.csv")


def test_a_controller_without_a_log_says_how_to_get_one():
    c = sim.SimController(0, 3, (0,), 14561, 1, "f", "l")
    with pytest.raises(sim.SimError, match="plant_log=True"):
        sim.plant_log(c)


def test_a_robot_files_plant_sets_the_sims_imperfections_and_its_tracker_log():
    from tdcr.robot import builtin_robot_text, parse_robot
    plant = parse_robot(builtin_robot_text("prototype") + "[plant]\nbacklash = 0.0004\ndeadband = 0.12\n"
                        "encoder_noise = 3\n", "plant.toml").plant
    args = sim.plant_arguments(plant)
    options = dict(zip(args[0::2], args[1::2]))
    assert float(options["--backlash"]) == pytest.approx(0.4)  # the sim takes mm
    assert float(options["--deadband"]) == 0.12 and float(options["--noise"]) == 3.0
    assert int(options["--plant-log-period"]) == sim.TRACKER_LOG_PERIOD_US
    # Tests that ask for the 1 ms plant log keep it; no [plant], no options; no deadband given,
    # the sim's own.
    assert "--plant-log-period" not in sim.plant_arguments(plant, plant_log=True)
    assert sim.plant_arguments(None) == []
    bare = parse_robot(builtin_robot_text("prototype") + "[plant]\n", "plant.toml").plant
    assert "--deadband" not in sim.plant_arguments(bare)
