"""Map format: shipped maps load; every invalid map fails with file, line and problem."""

from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest

from rlga_ros.core.maps import MapError, Pose, WorldMap, available_maps, load_map, parse_map
from rlga_ros.core.paths import config_dir, resolve_map

SHIPPED = ["training", "test", "door_100", "door_90", "door_80"]

GOOD = """\
format: rlga_map/1
name: box
walls:
  - points: [[0, 0], [4, 0], [4, 4], [0, 4]]
    closed: true
starts:
  - [1.0, 1.0, 0]
"""


def test_config_dir_and_resolve():
    assert (config_dir() / "maps" / "training.yaml").is_file()
    assert resolve_map("training") == config_dir() / "maps" / "training.yaml"
    assert str(resolve_map("some/dir/x.yaml")) == "some/dir/x.yaml"


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_maps_load(name):
    m = load_map(name)
    assert isinstance(m, WorldMap) and m.name == name
    assert m.segments.ndim == 2 and m.segments.shape[1] == 4 and len(m.segments) >= 4
    assert len(m.starts) >= 4 and all(isinstance(p, Pose) for p in m.starts)
    xmin, ymin, xmax, ymax = m.bounds
    assert xmax > xmin and ymax > ymin
    assert m.wall_side == "right"
    if name.startswith("door"):
        assert m.door is not None and m.start_region is not None
        assert m.door.width == pytest.approx(int(name.split("_")[1]) / 100)
        ends = m.door.frame_points()
        assert np.hypot(*(ends[1] - ends[0])) == pytest.approx(m.door.width)


def test_shipped_list():
    assert set(SHIPPED) <= set(available_maps())


def test_sample_start_door_region_and_starts():
    m = load_map("door_90")
    rng = np.random.default_rng(3)
    poses = [m.sample_start(rng) for _ in range(200)]
    n = m.door.normal
    for p in poses:
        dist_before = m.door.center[1] - p.y  # door normal is +y
        assert 1.4 <= dist_before <= 3.1
        assert abs(math.remainder(p.theta - n, 2 * math.pi)) <= math.radians(30) + 1e-9
    assert len({(p.x, p.y) for p in poses}) == 200
    t = load_map("training")
    assert all(t.sample_start(rng) in t.starts for _ in range(20))
    # deterministic from the generator
    a = [m.sample_start(np.random.default_rng(9)) for _ in range(3)]
    assert a[0] == a[1] == a[2]


def test_good_minimal_parses():
    m = parse_map(GOOD, "box.yaml")
    assert m.segments.shape == (4, 4) and m.starts == (Pose(1.0, 1.0, 0.0),)
    assert m.door is None and m.start_region is None


def _err(text: str) -> str:
    with pytest.raises(MapError) as ei:
        parse_map(textwrap.dedent(text), "/maps/bad_map.yaml")
    return str(ei.value)


def _assert_err(text: str, line: int, *needles: str) -> None:
    msg = _err(text)
    assert "bad_map.yaml" in msg, msg
    assert f"bad_map.yaml:{line}:" in msg, msg
    for n in needles:
        assert n in msg, msg


def test_unknown_format():
    _assert_err(GOOD.replace("rlga_map/1", "rlga_map/2"), 1, "unknown format", "rlga_map/2")


def test_missing_key():
    _assert_err(GOOD.replace("name: box\n", ""), 1, "missing", "'name'")


def test_unknown_key():
    _assert_err(GOOD + "colour: red\n", 8, "unknown key", "'colour'")
    _assert_err(GOOD.replace("    closed: true", "    closed: true\n    thickness: 3"), 6, "unknown key", "thickness")


def test_non_numeric_and_nonfinite():
    _assert_err(GOOD.replace("[4, 0]", "[four, 0]"), 4, "expected a number", "four")
    _assert_err(GOOD.replace("[1.0, 1.0, 0]", "[1.0, .nan, 0]"), 7, "finite")
    _assert_err(GOOD.replace("[4, 4]", "[.inf, 4]"), 4, "finite")


def test_short_polyline_and_zero_length():
    text = GOOD.replace("starts:", "  - points: [[2, 2]]\nstarts:")
    _assert_err(text, 6, "at least 2 points")
    text = GOOD.replace("starts:", "  - points:\n      - [2, 2]\n      - [2, 2]\nstarts:")
    _assert_err(text, 8, "zero-length")


def test_start_inside_wall():
    _assert_err(GOOD.replace("[1.0, 1.0, 0]", "[0.1, 1.0, 0]"), 7, "inside a wall")


DOOR = """\
format: rlga_map/1
name: door
walls:
  - points: [[0, 0], [6, 0], [6, 8], [0, 8]]
    closed: true
  - points: [[0, 4], [2.5, 4]]
  - points: [[3.5, 4], [6, 4]]
door: {center: [3.0, 4.0], width: 1.0, normal_deg: 90}
start_region: [[2, 1], [4, 1], [4, 2.5], [2, 2.5]]
starts:
  - [3.0, 2.0, 90]
"""


def test_door_ok_and_errors():
    m = parse_map(DOOR, "door.yaml")
    assert m.door.normal == pytest.approx(math.pi / 2)
    _assert_err(DOOR.replace("width: 1.0", "width: 0"), 8, "width must be > 0")
    _assert_err(DOOR.replace("width: 1.0", "width: 0.8"), 8, "not on a wall gap")
    _assert_err(DOOR.replace("center: [3.0, 4.0]", "center: [3.0, 5.0]"), 8, "not on a wall gap")
    blocked = DOOR.replace("door:", "  - points: [[3.0, 3.0], [3.0, 5.0]]\ndoor:")
    _assert_err(blocked, 9, "crosses the opening")
    _assert_err(DOOR.replace("[[2, 1], [4, 1], [4, 2.5], [2, 2.5]]", "[[2, 5], [4, 5], [3, 6]]"), 9, "start side")


def test_bad_yaml_syntax():
    _assert_err(GOOD.replace("[4, 0]", "[4, 0"), 5, "YAML syntax")


def test_file_not_found_lists_maps(tmp_path):
    with pytest.raises(MapError) as ei:
        load_map("no_such_map")
    msg = str(ei.value)
    assert "no_such_map.yaml" in msg and "not found" in msg and "training" in msg and "door_90" in msg


def test_load_from_path(tmp_path):
    p = tmp_path / "mine.yaml"
    p.write_text(GOOD.replace("[4, 4]", "[4, 4"))
    with pytest.raises(MapError, match=r"mine\.yaml:\d+: YAML syntax"):
        load_map(p)
    p.write_text(GOOD)
    assert load_map(str(p)).source == str(p)
