"""The live rig driven from elsewhere: in-process over python-can's virtual bus, across
processes over udp_multicast inside a private network namespace, and over SocketCAN where
vcan0 exists."""

import json
import os
import shutil
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import can
import numpy as np
import pytest
from impctl.firmware.build import DEFAULT_RATE_HZ
from impctl.host.cli import main
from impctl.host.rig import live
from impctl.protocol.limits import render_limits
from impctl.reference.command import ImpedanceCommand, isotropic

TARGET = np.array([0.55, 0.10, 0.95])
IMPCTL = [sys.executable, "-m", "impctl.host.cli"]


def _wait_for_rig(bus: can.BusABC, commits: int = 1, timeout_s: float = 20.0) -> None:
    """Until every axis's AXIS_STATUS shows ``commits`` commits (the rig's own hold set; 0:
    any status), however long the rig process takes to build its firmware and boot."""
    mon = live.Monitor()
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        msg = bus.recv(timeout=0.05)
        if msg is not None:
            mon.feed(msg)
        if all(mon.axes[n].commits is not None and mon.axes[n].commits >= commits
               for n in (1, 2, 3)):
            return
    raise AssertionError(f"the rig did not report {commits} commit(s) within {timeout_s} s")


def test_rig_follows_a_command_sent_on_the_virtual_bus():
    channel = f"impctl-{uuid.uuid4().hex[:8]}"
    rig_bus = can.Bus(interface="virtual", channel=channel)
    tool_bus = can.Bus(interface="virtual", channel=channel)
    out = {}
    t = threading.Thread(target=lambda: out.setdefault(
        "r", live.serve(rig_bus, duration_s=2.5, start=np.array([0.70, 0.0, 0.80]))))
    t.start()
    _wait_for_rig(tool_bus)
    live.send(tool_bus, ImpedanceCommand(x0=TARGET, k=isotropic(150.0), b=isotropic(40.0),
                                         error_limit=0.08))
    mon = live.Monitor()
    while t.is_alive():  # watch until the rig stops: the monitor's last view is the final one
        msg = tool_bus.recv(timeout=0.05)
        if msg is not None:
            mon.feed(msg)
    t.join()
    rig_bus.shutdown()
    tool_bus.shutdown()
    r = out["r"]
    assert r.external_frames >= 12 and r.commits == {1: 2, 2: 2, 3: 2}  # PING(s) + a set
    assert np.linalg.norm(np.array(r.x_final) - TARGET) < 0.005
    assert mon.axes[2].torque is not None and mon.axes[1].busy_t > 0
    assert all(mon.axes[n].safe == [] for n in (1, 2, 3))  # armed all along
    assert "SAFE" not in mon.line() and "ax3" in mon.line()
    # the rig's own status once a second: the periods it ran, those that missed the deadline
    assert 0 < mon.rig_periods <= r.ticks and 0 <= mon.rig_late <= r.late_ticks
    assert f"rig late {mon.rig_late}/{mon.rig_periods}" in mon.line()
    assert np.linalg.norm(np.array(mon.end_point()) - np.array(r.x_final)) < 0.002


def test_send_refuses_bad_input_naming_the_flag(capsys):
    assert main(["send", "--target", "0.5,0.1", "--interface", "virtual"]) == 2
    assert "--target: expected 3 values" in capsys.readouterr().err
    assert main(["send", "--target", "0.5,0.1,0.9", "--stiffness", "9000"]) == 2
    # what the rig holds (impctl zwidth) at send's default damping, 40 N·s/m
    k_max = render_limits(DEFAULT_RATE_HZ).k_max_at(40.0)
    assert f"must sum to ≤ {k_max:g} N/m" in capsys.readouterr().err  # names the limit
    assert main(["send", "--target", "0.5,0.1,0.9", "--obstacle", "0.6,0,0.8,0.01,10"]) == 2
    assert "radius" in capsys.readouterr().err


def _netns_or_skip() -> str:
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("needs root and iproute2 to make a private network namespace")
    name = f"impctl-{uuid.uuid4().hex[:8]}"
    made = subprocess.run(["ip", "netns", "add", name], capture_output=True, text=True)
    if made.returncode != 0:
        pytest.skip(f"cannot make a network namespace: {made.stderr.strip()}")
    for cmd in (["ip", "link", "set", "lo", "up"], ["ip", "route", "add", "224.0.0.0/4",
                                                    "dev", "lo"]):
        done = subprocess.run(["ip", "netns", "exec", name, *cmd], capture_output=True,
                              text=True)
        if done.returncode != 0:
            subprocess.run(["ip", "netns", "del", name], check=False)
            pytest.skip(f"cannot set up the namespace ({' '.join(cmd)}): {done.stderr.strip()}")
    return name


def _wait_for_rig_process(prefix: list[str], bus: list[str], env: dict,
                          timeout_s: float = 30.0) -> None:
    """Until a rig process on ``bus`` is up and its own hold set committed (as
    ``impctl monitor`` sees the axes' status)."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        seen = subprocess.run([*prefix, *IMPCTL, "monitor", *bus, "--duration", "0.3",
                               "--json"], capture_output=True, text=True, env=env)
        axes = json.loads(seen.stdout)["axes"] if seen.returncode == 0 else {}
        if len(axes) == 3 and all((a["commits"] or 0) >= 1 for a in axes.values()):
            return
    raise AssertionError(f"the rig process did not come up within {timeout_s} s")


def _across_processes(prefix: list[str], bus: list[str], tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    rig = subprocess.Popen([*prefix, *IMPCTL, "rig", *bus, "--duration", "10", "--json",
                            "--log", str(tmp_path / "bus.log")],
                           stdout=subprocess.PIPE, text=True, env=env)
    _wait_for_rig_process(prefix, bus, env)
    sent = subprocess.run([*prefix, *IMPCTL, "send", *bus, "--target",
                           ",".join(map(str, TARGET))], capture_output=True, text=True, env=env)
    assert sent.returncode == 0, sent.stdout + sent.stderr  # every axis confirmed it
    assert sent.stdout.count("accepted at seq 2") == 3
    mon = subprocess.run([*prefix, *IMPCTL, "monitor", *bus, "--duration", "1.0", "--json"],
                         check=True, capture_output=True, text=True, env=env)
    out, _ = rig.communicate(timeout=60)
    r = json.loads(out)
    m = json.loads(mon.stdout)
    assert r["external_frames"] >= 12 and set(r["commits"].values()) == {2}  # PING(s), a set
    assert np.linalg.norm(np.array(r["x_final"]) - TARGET) < 0.005, json.dumps([r, m])
    start = np.array([0.70, 0.0, 0.80])  # the rig's default start: the monitor saw the move
    assert m["frames"] > 50
    assert np.linalg.norm(np.array(m["end_point_m"]) - TARGET) < np.linalg.norm(start - TARGET)
    assert (tmp_path / "bus.log").read_text().count(" 20F#") == 2  # hold + the sent command


def test_rig_and_send_across_processes_over_udp_multicast(tmp_path):
    ns = _netns_or_skip()
    try:
        _across_processes(["ip", "netns", "exec", ns], ["--interface", "udp_multicast"],
                          tmp_path)
    finally:
        subprocess.run(["ip", "netns", "del", ns], check=False)


def test_two_senders_race_across_processes_over_udp_multicast(tmp_path):
    """Two `impctl send` processes at once against a rig process: every axis answers each
    sender (exit 0, or 1 with the reason: the sequence the other took, the alive counter of a
    set that came second, or "incomplete" when the two sets' records mixed), never both
    accepted at one sequence number; the three axes hold the same set, and the arm goes to
    a winner's target or, with no winner, stays where it was — never between."""
    ns = _netns_or_skip()
    other = np.array([0.60, -0.10, 0.85])
    pre, bus = ["ip", "netns", "exec", ns], ["--interface", "udp_multicast"]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    try:
        rig = subprocess.Popen([*pre, *IMPCTL, "rig", *bus, "--duration", "10", "--json"],
                               stdout=subprocess.PIPE, text=True, env=env)
        _wait_for_rig_process(pre, bus, env)
        senders = [subprocess.Popen([*pre, *IMPCTL, "send", *bus, "--target",
                                     ",".join(map(str, x)), *extra],
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                    env=env)
                   for x, extra in ((TARGET, []), (other, ["--stiffness", "300"]))]
        outs = [s.communicate(timeout=60) for s in senders]
        r = json.loads(rig.communicate(timeout=60)[0])
    finally:
        subprocess.run(["ip", "netns", "del", ns], check=False)
    codes = [s.returncode for s in senders]
    assert set(codes) <= {0, 1}, outs
    for (out, _err), code in zip(outs, codes, strict=True):
        answers = [line.strip() for line in out.splitlines() if line.strip().startswith("axis ")]
        assert len(answers) == 3, outs  # an answer per axis
        if code == 1:  # lost: the sequence the other took, its alive counter, or a mixture
            assert all("rejected — " in a for a in answers if "accepted" not in a), outs
    seqs = [{a.split("seq ")[-1] for a in out.splitlines() if "accepted at seq" in a}
            for out, _ in outs]
    assert not (seqs[0] & seqs[1]), outs  # never both told they won one sequence number
    assert len(set(r["commits"].values())) == 1  # every axis holds the same set
    x = np.array(r["x_final"])
    won = [t for t, c in zip((TARGET, other), codes, strict=True) if c == 0]
    if won:  # the arm goes to the winner's target (the later one, if both won in turn)
        assert min(np.linalg.norm(x - t) for t in won) < 0.005, (x, outs)
    else:  # frames of both in one set: neither is committed, the arm holds where it was
        assert set(r["commits"].values()) == {1}
        assert np.linalg.norm(x - np.array([0.70, 0.0, 0.80])) < 0.005, (x, outs)

def test_rig_and_send_across_processes_over_socketcan(tmp_path):
    if not Path("/sys/class/net/vcan0").exists():
        pytest.skip("no vcan0 here (this kernel has no SocketCAN: AF_CAN is unsupported)")
    _across_processes([], ["--interface", "socketcan", "--channel", "vcan0"], tmp_path)


def test_a_limp_rig_obeys_only_after_an_explicit_re_arm():
    channel = f"impctl-{uuid.uuid4().hex[:8]}"
    rig_bus = can.Bus(interface="virtual", channel=channel)
    tool_bus = can.Bus(interface="virtual", channel=channel)
    t = threading.Thread(target=lambda: live.serve(rig_bus, duration_s=2.0, hold=False))
    t.start()
    cmd = ImpedanceCommand(x0=TARGET, k=isotropic(150.0), b=isotropic(40.0), error_limit=0.08)
    mon = live.Monitor()

    def watch(seconds):
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            msg = tool_bus.recv(timeout=0.02)
            if msg is not None:
                mon.feed(msg)

    _wait_for_rig(tool_bus, commits=0)
    live.send(tool_bus, cmd)  # accepted, but the axes stay in their safe state
    watch(0.4)
    assert all(mon.axes[n].safe == ["boot"] for n in (1, 2, 3)), \
        {n: a.safe for n, a in mon.axes.items()}
    live.send(tool_bus, cmd, arm=True)
    watch(0.4)
    t.join()
    rig_bus.shutdown()
    tool_bus.shutdown()
    assert all(mon.axes[n].safe == [] for n in (1, 2, 3))
    assert all(mon.axes[n].commits == 2 for n in (1, 2, 3))


def _live_rig(seconds: float):
    """A live rig on a fresh virtual channel, in a thread: (thread, rig bus, a tool bus,
    the channel)."""
    channel = f"impctl-{uuid.uuid4().hex[:8]}"
    rig_bus = can.Bus(interface="virtual", channel=channel)
    tool_bus = can.Bus(interface="virtual", channel=channel)
    t = threading.Thread(target=lambda: live.serve(rig_bus, duration_s=seconds,
                                                   start=np.array([0.70, 0.0, 0.80])))
    t.start()
    _wait_for_rig(tool_bus)  # the rig's own hold command committed (the axes report its SEQ)
    return t, rig_bus, tool_bus, channel


def test_send_is_confirmed_by_every_axis_or_refused_with_the_reason():
    """A command every axis takes is confirmed per axis at its sequence number; a set sealed
    after a sequence the axes never accepted is refused (its alive counter or SEQ), with the
    reason and exit code 1; nothing answering is exit code 3."""
    t, rig_bus, tool_bus, _ = _live_rig(6.0)  # room for a loaded machine's slower rig
    cmd = ImpedanceCommand(x0=TARGET, k=isotropic(150.0), b=isotropic(40.0), error_limit=0.08)
    try:
        ok = live.send_confirmed(tool_bus, cmd, timeout_s=4.0)
        assert ok.ok and ok.exit_code == 0, ok.lines()
        assert {a.seq for a in ok.axes.values()} == {ok.seq}
        assert ok.lines()[0] == f"axis 1: accepted at seq {ok.seq}"
        bad = live.send_confirmed(tool_bus, cmd, seq=ok.seq + 4)
        assert bad.exit_code == 1 and not any(a.accepted for a in bad.axes.values())
        assert {a.reason for a in bad.axes.values()} <= {"alive", "seq"}
        assert all(a.seq == ok.seq for a in bad.axes.values())  # the axes kept the good set
        assert "rejected — " in bad.lines()[2]
    finally:
        t.join()
        rig_bus.shutdown()
        tool_bus.shutdown()
    empty = can.Bus(interface="virtual", channel=f"impctl-{uuid.uuid4().hex[:8]}")
    try:
        with pytest.raises(live.NoAnswer):
            live.send_confirmed(empty, cmd)
    finally:
        empty.shutdown()
    assert main(["send", "--target", "0.5,0.1,0.9", "--interface", "virtual", "--channel",
                 f"impctl-{uuid.uuid4().hex[:8]}"]) == 3


def test_racing_senders_never_mix_a_set_and_each_learns_its_fate(capsys):
    """Two senders at once, both after the same sequence number: the axes never commit a
    mixture (SET_CRC), at most one set wins, and each sender gets an answer per axis."""
    t, rig_bus, tool_bus, channel = _live_rig(3.5)
    other = can.Bus(interface="virtual", channel=channel)
    a = ImpedanceCommand(x0=TARGET, k=isotropic(150.0), b=isotropic(40.0), error_limit=0.08)
    b = ImpedanceCommand(x0=np.array([0.60, -0.10, 0.85]), k=isotropic(300.0),
                         b=isotropic(30.0), error_limit=0.08)
    try:
        last = live.last_sequence(tool_bus)
        out: dict[str, live.SendResult] = {}
        ta = threading.Thread(target=lambda: out.setdefault(
            "a", live.send_confirmed(tool_bus, a, seq=last)))
        tb = threading.Thread(target=lambda: out.setdefault(
            "b", live.send_confirmed(other, b, seq=last)))
        ta.start()
        tb.start()
        ta.join()
        tb.join()
        final = live.e2e_reports(tool_bus)
    finally:
        t.join()
        rig_bus.shutdown()
        tool_bus.shutdown()
        other.shutdown()
    ra, rb = out["a"], out["b"]
    assert ra.seq == rb.seq == last + 1
    assert not (ra.ok and rb.ok)
    for r in (ra, rb):
        assert set(r.axes) == {1, 2, 3}
        for ax in r.axes.values():
            assert ax.accepted or ax.reason in ("seq", "incomplete", "alive", "not committed")
    assert {rep["last_seq"] for rep in final.values()} <= {last, last + 1}


def test_live_rig_memory_stays_bounded_and_its_log_streams(tmp_path):
    """Run long enough for every history to pass its limit: each stays at the limit, and the
    bus log on disk holds every frame (it streams; python-can reads it back)."""
    log = tmp_path / "bus.log"
    bus = can.Bus(interface="virtual", channel=f"impctl-{uuid.uuid4().hex[:8]}")
    sizes: list[dict[str, int]] = []

    def on_tick(rig):
        sizes.append({"frames": len(rig.bus.frames),
                      **{f"{n}.{name}": len(getattr(b, name)) for n, b in rig.boards.items()
                         for name in ("dac_history", "sent", "ticks", "faults")}})

    try:
        r = live.serve(bus, duration_s=6.0, realtime=False, log=log, on_tick=on_tick,
                       history=40)
    finally:
        bus.shutdown()
    assert r.ticks == round(6.0 * DEFAULT_RATE_HZ)
    assert max(sizes[-1].values()) == 40 and all(max(s.values()) <= 40 for s in sizes)
    assert sizes[-1]["frames"] == 40 and sizes[-1]["1.ticks"] == 40
    frames = list(can.CanutilsLogReader(str(log)))
    assert len(frames) >= 10 * r.ticks  # joint states, partials, statuses, heartbeat
    assert sum(f.arbitration_id == 0x10 for f in frames) >= r.ticks  # every heartbeat


@pytest.mark.parametrize("what", ["rig", "run"])
def test_logs_survive_a_hard_kill(what, tmp_path):
    """SIGKILL in the middle of ``impctl rig --log`` or ``impctl run --out``: the bus log and
    the trajectory parse up to the last complete period."""
    import csv
    import signal

    log = tmp_path / "bus.log"
    if what == "rig":
        cmd = [*IMPCTL, "rig", "--interface", "virtual", "--channel",
               f"impctl-{uuid.uuid4().hex[:8]}", "--lockstep", "--duration", "600",
               "--log", str(log)]
    else:
        cmd = [*IMPCTL, "run", "free", "--duration", "600", "--out", str(tmp_path)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and (not log.exists() or
                                           log.read_bytes().count(b"\n") < 2_100):
        time.sleep(0.2)  # killed once the log holds more than the 2 000 lines checked
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    lines = log.read_text().splitlines()
    assert len(lines) > 2000
    good = lines if lines[-1].count("#") == 1 and log.read_text().endswith("\n") else lines[:-1]
    (tmp_path / "complete.log").write_text("\n".join(good) + "\n")
    frames = list(can.CanutilsLogReader(str(tmp_path / "complete.log")))
    assert len(frames) == len(good)
    if what == "run":
        with (tmp_path / "trajectory.csv").open() as fh:
            rows = list(csv.reader(fh))
        assert len(rows) > 20 and all(len(r) == len(rows[0]) for r in rows[:-1])


HOSTILE = r"""
import os, random, socket, time
import can, msgpack
from can.interfaces.udp_multicast.utils import pack_message
group, port = "239.74.163.2", 43113
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
rnd = random.Random(7)
t_end = time.monotonic() + 2.5
sent = 0
while time.monotonic() < t_end:
    kind = sent % 5
    if kind == 0:
        data = os.urandom(rnd.randrange(1, 200))                     # not msgpack
    elif kind == 1:
        data = msgpack.packb({"nonsense": rnd.random(), "arbitration_id": "x"})  # wrong fields
    elif kind == 2:
        data = os.urandom(60000) if sent % 25 == 2 else msgpack.packb([1, 2, 3])  # huge / odd
    else:                                                           # frames of any id and DLC
        dlc = rnd.randrange(0, 9)
        fid = rnd.choice([rnd.randrange(0, 0x800), 0x81, 0x82, 0x83, 0x191, 0x1A1, 0x20F])
        msg = can.Message(arbitration_id=fid, data=os.urandom(dlc), is_extended_id=False,
                          timestamp=time.time())
        if kind == 4 and sent % 3 == 0:
            msg = can.Message(arbitration_id=rnd.randrange(0, 1 << 29), data=os.urandom(8))
        data = pack_message(msg)
    try:
        s.sendto(data, (group, port))
    except OSError:
        pass
    sent += 1
    time.sleep(0.002)
print(sent)
"""


def test_rig_and_monitor_survive_hostile_traffic_on_the_multicast_group():
    """Garbage on the rig's multicast group — datagrams that are not msgpack, msgpack of the
    wrong shape, a 60 kB payload, and python-can frames of any identifier, DLC and content —
    for 2.5 s, from a bounded, self-stopping sender inside the private namespace: the rig runs
    its whole duration and the monitor its own, each counting what it dropped."""
    ns = _netns_or_skip()
    try:
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        pre = ["ip", "netns", "exec", ns]
        rig = subprocess.Popen([*pre, *IMPCTL, "rig", "--interface", "udp_multicast",
                                "--duration", "6", "--json"], stdout=subprocess.PIPE,
                               text=True, env=env)
        time.sleep(2.0)
        mon = subprocess.Popen([*pre, *IMPCTL, "monitor", "--interface", "udp_multicast",
                                "--duration", "3", "--json"], stdout=subprocess.PIPE,
                               text=True, env=env)
        hostile = subprocess.run([*pre, sys.executable, "-c", HOSTILE], capture_output=True,
                                 text=True, timeout=60, env=env)
        assert hostile.returncode == 0, hostile.stderr
        m_out, _ = mon.communicate(timeout=60)
        r_out, _ = rig.communicate(timeout=60)
    finally:
        subprocess.run(["ip", "netns", "del", ns], check=False)
    assert rig.returncode == 0 and mon.returncode == 0
    r, m = json.loads(r_out), json.loads(m_out)
    assert int(hostile.stdout) > 300
    assert r["ticks"] == round(6 * DEFAULT_RATE_HZ) and \
        r["dropped"].get("undecodable", 0) > 50, r["dropped"]
    assert sum(m["dropped"].values()) > 50 and m["frames"] > 100, m["dropped"]


def test_live_rig_reports_late_periods_as_it_goes():
    """Paced in real time, the rig writes a line every report interval: periods run, those
    that missed their real-time deadline in the interval and in all."""
    import io

    bus = can.Bus(interface="virtual", channel=f"impctl-{uuid.uuid4().hex[:8]}")
    out = io.StringIO()
    try:
        r = live.serve(bus, duration_s=1.6, report_every_s=0.5, report_to=out)
    finally:
        bus.shutdown()
    lines = out.getvalue().splitlines()
    assert 2 <= len(lines) <= 4
    assert all(line.startswith("impctl rig: ") and line.endswith(" in all") for line in lines)
    totals = [int(line.split()[-3]) for line in lines]
    assert totals == sorted(totals) and totals[-1] <= r.late_ticks  # a running count
    periods = [int(line.split()[4]) for line in lines]
    assert periods == sorted(periods) and 0 < periods[-1] <= r.ticks


def test_monitor_writes_lines_or_json_lines_when_not_on_a_terminal(capsys):
    """Into a pipe or a file the monitor writes one whole line per update (no carriage
    returns), or with --jsonl one JSON object per update."""
    t, rig_bus, tool_bus, channel = _live_rig(3.0)
    try:
        assert main(["monitor", "--interface", "virtual", "--channel", channel,
                     "--duration", "0.7"]) == 0
        lines = capsys.readouterr().out.splitlines()
        assert len(lines) >= 2 and all("\r" not in line for line in lines)
        assert lines[-1].startswith("X = (") and "ax3" in lines[-1]
        assert main(["monitor", "--interface", "virtual", "--channel", channel,
                     "--duration", "0.7", "--jsonl"]) == 0
        updates = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
        assert len(updates) >= 2 and updates[-1]["frames"] > updates[0]["frames"]
        assert updates[-1]["axes"]["3"]["commits"] == 1
    finally:
        t.join()
        rig_bus.shutdown()
        tool_bus.shutdown()


def test_send_takes_k_as_one_three_or_six_values(capsys):
    channel = f"impctl-{uuid.uuid4().hex[:8]}"
    base = ["send", "--target", "0.5,0.1,0.9", "--interface", "virtual", "--channel", channel]
    assert main([*base, "--stiffness", "100,200"]) == 2
    assert "--stiffness: one, three or six values, got 2" in capsys.readouterr().err
    assert main([*base, "--stiffness", "4000,4000,4000,3000,0,0"]) == 2  # row sum 7000:
    # refused at send's damping (40 N·s/m)
    assert "N/m" in capsys.readouterr().err
    for k in ("300", "300,200,100", "300,300,300,50,-20,10"):  # accepted, then no rig: 3
        assert main([*base, "--stiffness", k, "--timeout", "0.2"]) == 3
