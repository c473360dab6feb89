"""Readers of OpenFAST .out and CSV torque files: real small files written to tmp_path."""

from __future__ import annotations

import numpy as np
import pytest

from gearcm.pipelines.errors import DataError, TorqueFileError
from gearcm.pipelines.formats.torque import read_openfast_out, read_torque_csv, torque_unit_factor

# Layout of an OpenFAST v3 text output: 6 free-text lines, names, units, tab-separated rows.
OPENFAST_HEADER = (
    "\n"
    "Predictions were generated on 12-Dec-2025 at 14:02:11 using OpenFAST, compiled as a 64-bit "
    "application using double precision at commit v3.5.3\n"
    " linked with  NWTC Subroutine Library; ElastoDyn; InflowWind; AeroDyn; ServoDyn\n"
    "\n"
    "Description from the FAST input file: NREL 5.0 MW Baseline Wind Turbine (Onshore), "
    "turbulent wind 18 m/s class A\n"
    "\n"
)
CHANNELS = ["Time", "Wind1VelX", "RotSpeed", "GenSpeed", "RotTorq", "GenTq", "GenPwr"]
UNITS = ["(s)", "(m/s)", "(rpm)", "(rpm)", "(kN-m)", "(kN-m)", "(kW)"]
ROWS = [
    # time, wind, rot rpm, gen rpm, RotTorq kN-m, GenTq kN-m, GenPwr kW
    (0.0000, 18.12, 12.10, 1173.7, 4180.1, 43.09, 4999.9),
    (0.0125, 18.20, 12.11, 1174.3, 4195.6, 43.07, 5000.1),
    (0.0250, 18.31, 12.12, 1175.6, 4210.3, 43.02, 5000.0),
    (0.0375, 18.27, 12.12, 1175.9, 4201.8, 43.01, 4999.8),
]


def write_out(path, rows=ROWS, channels=CHANNELS, units=UNITS, header=OPENFAST_HEADER):
    lines = ["\t".join(channels), "\t".join(units)]
    for row in rows:
        lines.append("\t".join(f"{v:10.4E}" if isinstance(v, float) else str(v) for v in row))
    path.write_text(header + "\n".join(lines) + "\n", encoding="utf-8")
    return path


@pytest.fixture
def out_file(tmp_path):
    return write_out(tmp_path / "NREL5MW_turb.out")


# ----------------------------------------------------------------------------- OpenFAST


def test_openfast_rottorq_in_kNm_is_converted_to_Nm(out_file):
    t, q = read_openfast_out(out_file, "RotTorq")
    np.testing.assert_allclose(t, [0.0, 0.0125, 0.025, 0.0375])
    np.testing.assert_allclose(q, [4180.1e3, 4195.6e3, 4210.3e3, 4201.8e3])
    assert t.dtype == np.float64 and q.dtype == np.float64


def test_openfast_gentq_is_rottorq_over_gear_ratio(out_file):
    """Physical cross-check of the unit handling: GenTq ~ RotTorq / 97 at rated."""
    _, gen = read_openfast_out(out_file, "GenTq")
    _, rot = read_openfast_out(out_file, "RotTorq")
    np.testing.assert_allclose(gen, 43.0e3, rtol=0.01)  # rated generator torque 43,093.55 N m
    np.testing.assert_allclose(rot / gen, 97.0, rtol=0.02)


def test_openfast_channel_name_is_case_insensitive(out_file):
    _, a = read_openfast_out(out_file, "gentq")
    _, b = read_openfast_out(out_file, "GenTq")
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(("unit", "factor"), [("(kN·m)", 1e3), ("(kNm)", 1e3), ("(N-m)", 1.0), ("(Nm)", 1.0)])
def test_openfast_unit_spellings(tmp_path, unit, factor):
    units = UNITS[:4] + [unit] + UNITS[5:]
    path = write_out(tmp_path / "u.out", units=units)
    _, q = read_openfast_out(path, "RotTorq")
    np.testing.assert_allclose(q, np.array([r[4] for r in ROWS]) * factor)


def test_openfast_unit_with_space_inside_parentheses(tmp_path):
    units = UNITS[:4] + ["(kN m)"] + UNITS[5:]
    path = write_out(tmp_path / "u.out", units=units)
    _, q = read_openfast_out(path, "RotTorq")
    assert q[0] == pytest.approx(4180.1e3)


def test_openfast_free_text_line_starting_with_time_is_not_the_header(tmp_path):
    header = OPENFAST_HEADER + "Time series of the 10-min turbulent case\n"
    path = write_out(tmp_path / "h.out", header=header)
    t, _ = read_openfast_out(path, "GenTq")
    assert t.size == len(ROWS)


def test_openfast_other_channels_may_overflow(tmp_path):
    rows = [r[:6] + ("**********",) for r in ROWS]
    path = write_out(tmp_path / "o.out", rows=rows)
    _, q = read_openfast_out(path, "GenTq")
    assert q.size == len(ROWS)


def test_openfast_missing_file(tmp_path):
    path = tmp_path / "absent.out"
    with pytest.raises(TorqueFileError, match="absent.out.*not found"):
        read_openfast_out(path, "RotTorq")


def test_openfast_error_is_a_data_error(tmp_path):
    """One error hierarchy: a bad torque file is a DataError (exit code 1) naming the file."""
    with pytest.raises(DataError, match="absent.out"):
        read_openfast_out(tmp_path / "absent.out", "RotTorq")


def test_openfast_without_header(tmp_path):
    path = tmp_path / "bare.out"
    path.write_text("0.0\t1.0\n0.1\t2.0\n")
    with pytest.raises(TorqueFileError, match=r"bare\.out.*'Time'"):
        read_openfast_out(path, "RotTorq")


def test_openfast_without_units_line(tmp_path):
    path = tmp_path / "nounits.out"
    path.write_text("Time\tRotTorq\n0.0\t1.0\n0.1\t2.0\n")
    with pytest.raises(TorqueFileError, match="units line"):
        read_openfast_out(path, "RotTorq")


def test_openfast_channel_not_found_lists_available(out_file):
    with pytest.raises(TorqueFileError) as info:
        read_openfast_out(out_file, "LSShftTq")
    message = str(info.value)
    assert "LSShftTq" in message and str(out_file) in message
    for name in CHANNELS:
        assert name in message


def test_openfast_non_torque_unit_is_rejected(out_file):
    with pytest.raises(TorqueFileError, match="GenPwr.*unit"):
        read_openfast_out(out_file, "GenPwr")


def test_openfast_non_numeric_value_reports_line(tmp_path):
    rows = list(ROWS)
    rows[2] = rows[2][:4] + ("NaNx",) + rows[2][5:]
    path = write_out(tmp_path / "bad.out", rows=rows)
    # 6 free-text lines, names on line 7, units on 8, data rows from line 9
    with pytest.raises(TorqueFileError, match=r"line 11.*'NaNx'.*RotTorq"):
        read_openfast_out(path, "RotTorq")


def test_openfast_non_finite_value_is_rejected(tmp_path):
    rows = list(ROWS)
    rows[1] = rows[1][:5] + ("nan",) + rows[1][6:]
    path = write_out(tmp_path / "nan.out", rows=rows)
    with pytest.raises(TorqueFileError, match="line 10"):
        read_openfast_out(path, "GenTq")


def test_openfast_short_row(tmp_path):
    path = write_out(tmp_path / "short.out", rows=list(ROWS) + [(0.05, 18.0, 12.1)])
    with pytest.raises(TorqueFileError, match="line 13.*columns"):
        read_openfast_out(path, "GenTq")


def test_openfast_non_increasing_time(tmp_path):
    rows = list(ROWS)
    rows[3] = (0.0250,) + rows[3][1:]
    path = write_out(tmp_path / "time.out", rows=rows)
    with pytest.raises(TorqueFileError, match="line 12.*strictly increasing"):
        read_openfast_out(path, "GenTq")


@pytest.mark.parametrize("n_rows", [0, 1])
def test_openfast_too_few_rows(tmp_path, n_rows):
    path = write_out(tmp_path / "few.out", rows=ROWS[:n_rows])
    with pytest.raises(TorqueFileError, match="at least 2"):
        read_openfast_out(path, "GenTq")


# ----------------------------------------------------------------------------------- CSV


@pytest.fixture
def csv_file(tmp_path):
    path = tmp_path / "torque.csv"
    path.write_text(
        "# HSS torque logged by the test rig\n"
        "time,speed_rpm,torque\n"
        "0.00,1173.7,43093.5\n"
        "0.01,1174.0,43080.2\n"
        "0.02,1174.4,43071.9\n"
    )
    return path


def test_csv_reads_columns(csv_file):
    t, q = read_torque_csv(csv_file, "torque")
    np.testing.assert_allclose(t, [0.0, 0.01, 0.02])
    np.testing.assert_allclose(q, [43093.5, 43080.2, 43071.9])


def test_csv_kNm_unit_and_custom_time_column(tmp_path):
    path = tmp_path / "k.csv"
    path.write_text("t_s;GenTq\n0.0;43.09\n0.5;43.10\n1.0;43.08\n")
    t, q = read_torque_csv(path, "GenTq", time_column="t_s", torque_unit="kN-m")
    np.testing.assert_allclose(t, [0.0, 0.5, 1.0])
    np.testing.assert_allclose(q, [43090.0, 43100.0, 43080.0])


def test_csv_tab_delimited_and_whitespace_in_names(tmp_path):
    path = tmp_path / "tab.csv"
    path.write_text(" Time \t Torque \n0\t1.5\n1\t2.5\n")
    t, q = read_torque_csv(path, "torque", time_column="time", torque_unit="kNm")
    np.testing.assert_allclose(q, [1500.0, 2500.0])


def test_csv_unknown_unit_is_refused_naming_it(csv_file):
    with pytest.raises(TorqueFileError, match="torque_unit: unsupported torque unit 'lbf ft'"):
        read_torque_csv(csv_file, "torque", torque_unit="lbf ft")


def test_csv_missing_file(tmp_path):
    with pytest.raises(TorqueFileError, match="nothing.csv.*not found"):
        read_torque_csv(tmp_path / "nothing.csv", "torque")


def test_csv_empty_file(tmp_path):
    path = tmp_path / "empty.csv"
    path.write_text("\n\n")
    with pytest.raises(TorqueFileError, match="header"):
        read_torque_csv(path, "torque")


def test_csv_column_not_found_lists_available(csv_file):
    with pytest.raises(TorqueFileError) as info:
        read_torque_csv(csv_file, "GenTq")
    message = str(info.value)
    assert "GenTq" in message and "time, speed_rpm, torque" in message and "torque.csv" in message
    with pytest.raises(TorqueFileError, match="time column 'seconds'"):
        read_torque_csv(csv_file, "torque", time_column="seconds")


def test_csv_non_numeric_value_reports_line(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("time,torque\n0,1\n1,oops\n2,3\n")
    with pytest.raises(TorqueFileError, match=r"line 3.*'oops'"):
        read_torque_csv(path, "torque")


def test_csv_short_row(tmp_path):
    path = tmp_path / "short.csv"
    path.write_text("time,speed,torque\n0,1,2\n1,1\n")
    with pytest.raises(TorqueFileError, match="line 3.*columns"):
        read_torque_csv(path, "torque")


def test_csv_non_increasing_time(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text("time,torque\n0,1\n1,2\n0.5,3\n")
    with pytest.raises(TorqueFileError, match="line 4.*strictly increasing"):
        read_torque_csv(path, "torque")


def test_csv_too_few_rows(tmp_path):
    path = tmp_path / "one.csv"
    path.write_text("time,torque\n0,1\n")
    with pytest.raises(TorqueFileError, match="at least 2"):
        read_torque_csv(path, "torque")


def test_csv_header_without_delimiter(tmp_path):
    path = tmp_path / "single.csv"
    path.write_text("torque\n1\n2\n")
    with pytest.raises(TorqueFileError, match="header"):
        read_torque_csv(path, "torque")


@pytest.mark.parametrize(
    ("unit", "factor"),
    [
        ("N m", 1.0),
        ("N-m", 1.0),
        ("Nm", 1.0),
        ("N·m", 1.0),
        ("kN m", 1e3),
        ("(kN-m)", 1e3),
        ("kN·m", 1e3),
        ("KNM", 1e3),
    ],
)
def test_torque_unit_factor(unit, factor):
    assert torque_unit_factor(unit) == factor


@pytest.mark.parametrize("unit", ["kW", "(rpm)", "MN-m", "lbf-ft", ""])
def test_torque_unit_factor_rejects(unit):
    with pytest.raises(ValueError):
        torque_unit_factor(unit)
