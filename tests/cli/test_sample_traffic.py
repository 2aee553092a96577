"""``muas sample-traffic`` as a user runs it: the table written, determinism, bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from muas.cli.main import main
from muas.data import read_table


def run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as caught:
        main(["sample-traffic", *args])
    out, err = capsys.readouterr()
    code = caught.value.code
    return (code if isinstance(code, int) else 0), out, err


def test_help_has_an_example(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "--help")
    assert code == 0
    assert "Example:" in out
    assert "muas sample-traffic" in out


def test_writes_a_valid_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "traffic.parquet"
    code, stdout, err = run(
        capsys, "--model", "rotorcraft", "--tracks", "5", "--duration", "20", "--out", str(out),
        "--seed", "3", "--altitude-layer", "1",
    )  # fmt: skip
    assert code == 0, err
    assert "wrote 5 tracks of rotorcraft" in stdout
    table = read_table(out)
    assert table.n_trajectories == 5
    assert table.has_velocities
    frame = table.frame
    assert set(frame["role"]) == {"manned"}
    assert set(frame["aircraft"]) == {"rotorcraft"}
    assert (frame["altitude_layer"] == 1).all()
    first = table.trajectory(table.traj_ids[0])
    assert len(first) == 201
    np.testing.assert_allclose(np.diff(first["t"].to_numpy()), 0.1, atol=1e-9)
    assert frame["z"].between(50 * 0.3048 - 1e-9, 5000 * 0.3048).all()
    assert table.metadata["encounter_model"]["name"] == "rotorcraft"


def test_same_seed_same_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    frames = []
    for name, seed in (("a.csv", "7"), ("b.csv", "7"), ("c.csv", "8")):
        args = ["--model", "fwse-1200only", "--tracks", "3", "--duration", "10"]
        args += ["--dt", "0.5", "--out", str(tmp_path / name), "--seed", seed]
        code, _, err = run(capsys, *args)
        assert code == 0, err
        frames.append(read_table(tmp_path / name).frame)
    pd.testing.assert_frame_equal(frames[0], frames[1])
    assert not frames[0][["x", "y", "z"]].equals(frames[2][["x", "y", "z"]])
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--model", "glider"], "unknown encounter model 'glider'"),
        (["--model", "rotorcraft", "--altitude-layer", "9"], "altitude layer 9 is out of range"),
        (["--model", "rotorcraft", "--tracks", "0"], "--tracks must be at least 1"),
        (["--model", "rotorcraft", "--duration", "0"], "--duration must be positive"),
        (["--model", "BADFILE"], "section '# labels_initial' is missing"),
    ],
)
def test_bad_input_exits_2_with_one_line_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], message: str
) -> None:
    bad_file = tmp_path / "model.txt"
    bad_file.write_text("# something_else\n1 2 3\n")
    args = [str(bad_file) if a == "BADFILE" else a for a in args]
    defaults = {"--tracks": "2", "--duration": "10"}
    for flag, value in defaults.items():
        if flag not in args:
            args += [flag, value]
    out = tmp_path / "out.parquet"
    code, _stdout, err = run(capsys, *args, "--out", str(out))
    assert code == 2
    assert len(err.strip().splitlines()) == 1, err
    assert message in err
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["model.txt"]
