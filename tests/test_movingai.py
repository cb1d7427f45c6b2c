"""The MovingAI benchmark's .map / .scen files (vin_jax.data.movingai): round trips and every
malformed-file case refused with the file and line (and column) named."""

import numpy as np
import pytest

from vin_jax.data import movingai

MAP = """type octile
height 3
width 5
map
.@G.T
S..O.
W...@
"""

SCEN = (
    "version 1\n"
    "0\ttiny.map\t5\t3\t0\t1\t3\t0\t3.41421356\n"
    "1\ttiny.map\t5\t3\t4\t1\t1\t2\t4.82842712\n"
)


def test_read_map_chars_and_orientation(tmp_path):
    path = tmp_path / "tiny.map"
    path.write_text(MAP)
    obs = movingai.read_map(path)
    expected = np.array(
        [[0, 1, 0, 0, 1], [0, 0, 0, 1, 0], [1, 0, 0, 0, 1]], bool
    )  # rows are y, columns x
    assert obs.dtype == bool and obs.shape == (3, 5)
    np.testing.assert_array_equal(obs, expected)


def test_map_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    obs = rng.random((7, 11)) < 0.3
    path = movingai.write_map(tmp_path / "r.map", obs)
    np.testing.assert_array_equal(movingai.read_map(path), obs)


def test_read_scen_columns_are_x(tmp_path):
    path = tmp_path / "tiny.map.scen"
    path.write_text(SCEN)
    s = movingai.read_scen(path)
    assert len(s) == 2 and s.map_name == ("tiny.map", "tiny.map")
    np.testing.assert_array_equal(s.bucket, [0, 1])
    np.testing.assert_array_equal(s.start, [[1, 0], [1, 4]])  # (row, col) = (y, x)
    np.testing.assert_array_equal(s.goal, [[0, 3], [2, 1]])
    np.testing.assert_array_equal(s.map_shape, [[3, 5], [3, 5]])
    assert s.start.dtype == np.int32 and s.goal.dtype == np.int32
    assert s.optimal.dtype == np.float64
    np.testing.assert_allclose(s.optimal, [3.41421356, 4.82842712])


def test_scen_version_1_0_and_spaces(tmp_path):
    path = tmp_path / "a.scen"
    path.write_text("version 1.0\n0 tiny.map 5 3 0 1 3 0 3.5\n\n")
    s = movingai.read_scen(path)
    np.testing.assert_array_equal(s.start, [[1, 0]])


def test_scen_round_trip(tmp_path):
    (tmp_path / "in.scen").write_text(SCEN)
    s = movingai.read_scen(tmp_path / "in.scen")
    t = movingai.read_scen(movingai.write_scen(tmp_path / "out.scen", s))
    for name in ("bucket", "map_shape", "start", "goal"):
        np.testing.assert_array_equal(getattr(t, name), getattr(s, name))
    assert t.map_name == s.map_name
    np.testing.assert_allclose(t.optimal, s.optimal, atol=1e-8)


@pytest.mark.parametrize(
    "text, match",
    [
        (MAP.replace("S..O.", "S..X."), r"line 6, column 4: unknown map character 'X'"),
        (MAP.replace("W...@\n", ""), r"line 7: expected 3 map rows \(height 3\), got 2"),
        (MAP + ".....\n", r"line 8: expected 3 map rows \(height 3\), got 4"),
        (MAP.replace("S..O.", "S..O"), r"line 6: expected 5 characters \(width 5\), got 4"),
        (MAP.replace("type octile", "type grid"), r"line 1: expected 'type octile'"),
        (MAP.replace("height 3", "rows 3"), r"line 2: expected 'height <value>'"),
        (MAP.replace("width 5", "width five"), r"line 3: width: expected an int >= 1"),
        (MAP.replace("map\n", "grid\n"), r"line 4: expected 'map'"),
        ("type octile\n", r"line 2: expected 'height \.\.\.', the file ends"),
    ],
)
def test_malformed_map_refused(tmp_path, text, match):
    path = tmp_path / "bad.map"
    path.write_text(text)
    with pytest.raises(ValueError, match=match) as e:
        movingai.read_map(path)
    assert str(path) in str(e.value)


@pytest.mark.parametrize(
    "text, match",
    [
        ("version 2\n0\tm.map\t5\t3\t0\t1\t3\t0\t3.0\n", r"line 1: expected 'version 1'"),
        ("", r"line 1: expected 'version 1' or 'version 1.0', got 'an empty file'"),
        (SCEN + "2\ttiny.map\t5\t3\t0\t1\t3\t0\n", r"line 4: expected 9 fields .* got 8"),
        (SCEN.replace("\t4\t1\t1\t2\t", "\t4\tone\t1\t2\t"), r"line 3: start y: expected an int"),
        (SCEN.replace("3.41421356", "abc"), r"line 2: optimal length: expected a number"),
        (SCEN.replace("3.41421356", "-1"), r"line 2: optimal length: expected >= 0"),
        (SCEN.replace("\t4\t1\t1\t2\t", "\t5\t1\t1\t2\t"), r"line 3: start \(x 5, y 1\) is off"),
        (SCEN.replace("\t1\t2\t4.82", "\t1\t3\t4.82"), r"line 3: goal \(x 1, y 3\) is off"),
    ],
)
def test_malformed_scen_refused(tmp_path, text, match):
    path = tmp_path / "bad.scen"
    path.write_text(text)
    with pytest.raises(ValueError, match=match) as e:
        movingai.read_scen(path)
    assert str(path) in str(e.value)


def test_write_map_refuses_non_bool(tmp_path):
    with pytest.raises(ValueError, match="obstacles: expected bool"):
        movingai.write_map(tmp_path / "x.map", np.zeros((3, 3), int))
