"""snake_mj.progress.CountBar: runs done of the total, the session's rate and the ETA."""

from snake_mj.progress import CountBar, _duration


def test_the_count_bar_says_done_total_rate_and_eta(capsys):
    bar = CountBar(enabled=False, label="sweep", log_every=1e-9)   # a log line at every call
    bar(40, 100)                                                   # 40 were done before this session
    bar.start -= 10.0                                              # as if 10 s had passed
    bar(60, 100)
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert line.startswith("sweep [") and "60/100 runs" in line
    rate = float(line.split("runs  ")[1].split(" runs/s")[0])
    assert abs(rate - 2.0) < 0.01                                  # 20 runs in 10 s, not 60
    assert line.endswith("ETA 20s")                                # 40 left at 2 runs/s


def test_durations_read_as_h_m_s():
    assert [_duration(s) for s in (5, 75, 3725, float("inf"))] == ["5s", "1m15s", "1h02m", "?"]


def test_disabled_without_a_log_interval_writes_nothing(capsys):
    bar = CountBar(enabled=False)
    bar(1, 2)
    bar.close()
    assert capsys.readouterr().err == ""


def test_the_run_bar_says_the_eta_at_the_real_time_factor_so_far(capsys):
    from snake_mj.progress import ProgressBar

    bar = ProgressBar(enabled=True)
    bar.start -= 10.0                          # 10 s of wall time for 50 simulated seconds: 5x real time
    bar(50.0, 200.0)
    line = capsys.readouterr().err
    assert "5.0x real time" in line and "ETA 30s" in line    # 150 s left at 5x
    bar(200.0, 200.0)
    assert "ETA 0s" in capsys.readouterr().err
