import io

from rtctl.progress import Progress


def test_progress_lines_without_a_terminal():
    buf = io.StringIO()
    bar = Progress(10, desc="gen", unit="traj", stream=buf, log_every_s=0.0)
    for _ in range(10):
        bar.update()
    bar.close()
    lines = buf.getvalue().strip().splitlines()
    assert lines[-1].startswith("gen [########################] 10/10 100.0%")
    assert "traj/s" in lines[-1] and "eta" in lines[-1]


def test_resumed_units_do_not_count_towards_the_rate():
    bar = Progress(100, initial=90, stream=io.StringIO())
    assert bar.rate == 0.0
    assert "90/100" in bar.line()
