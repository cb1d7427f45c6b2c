"""Progress text: done/total, rate and ETA."""

from vin_jax import progress


def test_status_gives_rate_and_eta():
    assert progress.status(30, 100, 2.4, "maps") == "30/100 (30%), 12.5 maps/s, ETA 6s"
    assert progress.status(100, 100, 4.0) == "100/100 (100%), 25/s"
    assert progress.status(0, 10, 0.0) == "0/10 (0%)"


def test_duration_formats():
    assert [progress.duration(s) for s in (0.4, 59, 61, 3599, 3725)] == [
        "0s",
        "59s",
        "1m01s",
        "59m59s",
        "1h02m",
    ]
