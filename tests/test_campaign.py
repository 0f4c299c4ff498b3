"""Campaigns (accuracy, fuzz, Z-width, sweep) give the same result for any number of workers
and on a Dask cluster: every work item carries its own seed."""

import json

import distributed
import pytest
from impctl.host.campaigns import campaign, fixedpoint, fuzz, sweep
from impctl.host.cli import main, parse_seeds


def test_accuracy_is_the_same_for_any_number_of_workers():
    one = fixedpoint.accuracy(120, seed=5, workers=1, chunk=40)
    two = fixedpoint.accuracy(120, seed=5, workers=2, chunk=40)
    assert one == two
    assert one["samples"] == 120 and one["mismatches_vs_golden"] == 0
    assert all(0 < a["max_err_lsb"] < 10 for a in one["axes"])


def test_fuzz_is_the_same_for_any_number_of_workers():
    one = fuzz.fuzz(900, seed=2, workers=1, chunk=300)
    two = fuzz.fuzz(900, seed=2, workers=2, chunk=300)
    assert one == two
    assert one["boards"] == 3 and one["frames"] == 900 == sum(one["by_kind"].values())
    assert one["crashes"] == one["accepted_invalid"] == one["mismatches_vs_golden"] == 0
    assert sum(one["rejected"].values()) > 0  # the boards refused the bad frames


def test_sweep_rows_are_the_same_for_any_number_of_workers(tmp_path):
    args = ("figure3", [0, 1], [300.0, 400.0, 5000.0], [None], 50, "float", 1.0)
    one = sweep.sweep(*args, workers=1)
    assert one == sweep.sweep(*args, workers=2)
    assert [(r["k_n_per_m"], r["seed"]) for r in one["rows"]] == \
        [(300.0, 0), (300.0, 1), (400.0, 0), (400.0, 1), (5000.0, 0), (5000.0, 1)]
    refused = [r for r in one["rows"] if r.get("error")]
    assert len(refused) == 2 and all("N/m" in r["error"] for r in refused)  # names the limit
    assert [s["refused"] for s in one["summary"]] == [0, 0, 2]
    files = sweep.write(one, tmp_path)
    assert [f.name for f in files] == ["rows.jsonl", "rows.csv", "summary.json", "sweep.png"]
    assert len(files[0].read_text().splitlines()) == 6
    assert len(files[1].read_text().splitlines()) == 7  # a header and a row per run
    assert files[3].stat().st_size > 10_000


def test_campaigns_run_on_a_dask_cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        addr = cluster.scheduler_address
        on_dask = fixedpoint.accuracy(80, seed=5, scheduler=addr, chunk=40)
        rows = sweep.sweep("free", [0, 1], [None], [None], 50, "float", 1.0, scheduler=addr)
    assert on_dask == fixedpoint.accuracy(80, seed=5, workers=1, chunk=40)
    assert rows == sweep.sweep("free", [0, 1], [None], [None], 50, "float", 1.0, workers=1)


def test_a_scheduler_that_does_not_answer_is_a_clear_error(capsys, monkeypatch):
    monkeypatch.setattr(campaign, "SCHEDULER_TIMEOUT_S", 1)  # the error, not the wait
    with pytest.raises(campaign.SchedulerError, match="no Dask scheduler answers"):
        campaign.run(abs, [1, 2], scheduler="tcp://127.0.0.1:9")
    assert main(["accuracy", "--samples", "10", "--scheduler", "tcp://127.0.0.1:9"]) == 2
    assert "no Dask scheduler answers at tcp://127.0.0.1:9" in capsys.readouterr().err


def test_cli_sweep_and_its_seed_lists(capsys, tmp_path):
    assert parse_seeds("0-2,9") == [0, 1, 2, 9] and parse_seeds("4") == [4]
    assert main(["sweep", "free", "--seeds", "3-1"]) == 2
    assert "runs backwards" in capsys.readouterr().err
    assert main(["sweep", "free", "--seeds", "0-1", "--engine", "float", "--duration", "1",
                 "--workers", "1", "--json", "--out", str(tmp_path)]) == 0
    r = json.loads(capsys.readouterr().out)
    assert [row["seed"] for row in r["rows"]] == [0, 1] and len(r["files"]) == 4
    assert main(["sweep", "free", "--engine", "float", "--exact"]) == 2
    assert "--exact is a mode of the rig" in capsys.readouterr().err


def test_sweep_on_the_exact_rig_is_run_with_exact(capsys):
    """``impctl sweep --exact``: each run is the exact rig's (every frame on time), the same as
    ``impctl run --exact`` gives for that seed."""
    assert main(["sweep", "free", "--seeds", "0", "--duration", "0.3", "--exact", "--workers",
                 "1", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["exact"] and len(r["rows"]) == 1
    assert main(["run", "free", "--duration", "0.3", "--exact", "--json"]) == 0
    one = json.loads(capsys.readouterr().out)
    assert one["exact"] and one["late_deliveries"] == 0
    assert r["rows"][0]["final_error_m"] == one["final_error_m"]
    assert main(["run", "free", "--engine", "float", "--exact"]) == 2
    assert "--exact is a mode of the rig" in capsys.readouterr().err


def _square_until_3(x: int) -> int:
    if x == 3:
        raise KeyboardInterrupt
    return x * x


def test_ctrl_c_stops_a_campaign_and_keeps_what_finished():
    with pytest.raises(campaign.Interrupted) as stop:
        campaign.run(_square_until_3, list(range(6)), workers=1)
    assert stop.value.done == [0, 1, 4]

    def stop_after_two(done: int, total: int) -> None:  # Ctrl-C once two chunks are in
        if done >= 80:  # samples done
            raise KeyboardInterrupt

    for workers in (1, 2):
        r = fixedpoint.accuracy(120, seed=5, workers=workers, chunk=40, progress=stop_after_two)
        assert r["interrupted"] and r["samples"] == 80 and r["mismatches_vs_golden"] == 0
    assert not fixedpoint.accuracy(80, seed=5, workers=1, chunk=40)["interrupted"]
