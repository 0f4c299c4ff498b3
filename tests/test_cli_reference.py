"""The first CLI commands: mobility, figures, the float run, and bad input."""

import json

import numpy as np
import pytest
from impctl.host.cli import main
from impctl.reference import mobility


def test_mobility_json(capsys):
    assert main(["mobility", "--lengths", "1,2,3", "--density", "2", "--q", "0.3,0.5,0.7",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    w = mobility.planar_mobility(np.array([1, 2, 3.0]), 2.0, np.array([0.3, 0.5, 0.7]))
    np.testing.assert_allclose(out["W"], w)
    for val, vec in zip(out["eigenvalues"], out["eigenvectors"], strict=True):
        np.testing.assert_allclose(w @ vec, val * np.array(vec), atol=1e-12)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["mobility", "--q", "0.1,0.2"], "--q: expected 3 values"),
        (["mobility", "--q", "0.1,x,0.2"], "--q: expected comma-separated numbers"),
        (["mobility", "--q", "0,0,0", "--density", "-1"], "--density"),
        (["mobility", "--q", "0,0,0", "--lengths", "1,0,3"], "--lengths"),
    ],
)
def test_mobility_bad_input(capsys, argv, message):
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_run_rate_out_of_range(capsys):
    with pytest.raises(SystemExit):
        main(["run", "figure3", "--rate", "0"])
    assert "--rate" in capsys.readouterr().err


def test_figures_written(tmp_path):
    for n in (1, 2):
        assert main(["figure", str(n), "--out", str(tmp_path)]) == 0
        png = tmp_path / f"figure{n}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
