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


def test_mobility_json_lists_each_eigenvector_as_a_row(capsys):
    """The JSON's eigenvectors are rows (row i belongs to eigenvalue i), the Python object's
    columns; at this configuration the eigenvector matrix is not symmetric, so a swap shows."""
    q = [0.1, 0.2, 0.3]
    assert main(["mobility", "--q", ",".join(map(str, q)), "--density", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    g = mobility.gyration(mobility.planar_mobility(np.array([1, 2, 3.0]), 2.0, np.array(q)))
    assert not np.allclose(g.eigenvectors, g.eigenvectors.T)
    np.testing.assert_allclose(out["eigenvectors"], g.eigenvectors.T)
    w = np.array(out["W"])
    for val, row in zip(out["eigenvalues"], out["eigenvectors"], strict=True):
        np.testing.assert_allclose(w @ row, val * np.array(row), atol=1e-12)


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


def test_lists_that_start_negative_are_taken_as_typed(capsys):
    """``--q -0.7,2.1,0.2`` (argparse alone takes the list for an option and refuses it)."""
    import json

    from impctl.host.cli import negative_values_joined

    assert negative_values_joined(["mobility", "--q", "-0.7,2.1,0.2", "--json"]) == \
        ["mobility", "--q=-0.7,2.1,0.2", "--json"]
    assert negative_values_joined(["send", "--target", "-.2,0.5,0.9"]) == \
        ["send", "--target=-.2,0.5,0.9"]
    assert negative_values_joined(["run", "figure3", "-h"]) == ["run", "figure3", "-h"]
    assert main(["mobility", "--lengths", "1,2,3", "--q", "-0.7,2.1,0.2", "--json"]) == 0
    typed = json.loads(capsys.readouterr().out)
    assert main(["mobility", "--lengths", "1,2,3", "--q=-0.7,2.1,0.2", "--json"]) == 0
    assert typed == json.loads(capsys.readouterr().out)  # the same as the = form


def test_an_unwritable_out_folder_is_a_one_line_error(capsys):
    from impctl.host.cli import main

    assert main(["run", "figure3", "--out", "/proc/impctl-out"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("impctl run: error: --out: cannot write into ")
    assert main(["figure", "1", "--out", "/proc/impctl-out"]) == 2
    assert "--out: cannot write into /proc/impctl-out" in capsys.readouterr().err
