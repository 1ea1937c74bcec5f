"""The topic contract (rlga_ros/core/contract.py) is the one home of its facts: no other module spells them."""

import math
import re
from pathlib import Path
from types import SimpleNamespace as NS

import pytest

from rlga_ros.core import contract

ROOT = Path(__file__).resolve().parents[1]

# literals that only the contract may write (the copies issue 11 found: "not imported: no rclpy here")
OWN = {
    "READY_PREFIX": r'"RLGA_READY"',
    "STATE_JOINT": r'"som_state"',
    "SONAR_FRAME_FORMAT": r'"sonar_%02d"',
    "LOCKSTEP_DEPTH": r"\bLOCKSTEP_DEPTH\s*=\s*1000\b",
    "N_SONARS": r"\bN_SONARS\s*=\s*16\b",
    "stamp_ns": r"\.sec\)?\s*\*\s*1_000_000_000",
    "REP 117 reading": r"float\(\w+\.max_range\) if r > 0|if math\.isinf\(r\)",
    "scan topic": r'\{\w+\}_scan"|sonar_scan"',
}
HOMES = {"N_SONARS": "rlga_ros/core/cycles.py"}  # the contract re-exports the assembler's constant


def test_no_module_repeats_the_contract():
    found = []
    for path in sorted((ROOT / "rlga_ros").rglob("*.py")):
        rel = str(path.relative_to(ROOT))
        if rel == "rlga_ros/core/contract.py":
            continue
        text = path.read_text()
        for name, pattern in OWN.items():
            if HOMES.get(name) == rel:
                continue
            for m in re.finditer(pattern, text):
                line = text[: m.start()].count("\n") + 1
                found.append(f"{rel}:{line}: {name}")
    assert not found, "use rlga_ros.core.contract instead of a copy:\n" + "\n".join(found)


def test_bag_and_launcher_share_the_contract():
    from rlga_ros import bags, launcher

    assert launcher.READY_PREFIX is contract.READY_PREFIX
    spec = bags.TopicSpec("cmd_vel", bags.TWIST, "command")
    assert bags.offered_qos(spec, "lockstep") == contract.command_qos("lockstep")
    assert bags.offered_qos(spec, "lockstep").depth == contract.LOCKSTEP_DEPTH
    sonar = bags.TopicSpec("sonar", bags.RANGE, "sensor")
    assert bags.offered_qos(sonar, "realtime") == contract.QosSpec(False, contract.SENSOR_DATA_DEPTH)
    assert [t.name for t in bags.graph_topics("per_topic")][:16] == contract.sonar_topics("per_topic")


def _range(r, lo=0.15, hi=6.5):
    return NS(range=r, min_range=lo, max_range=hi, header=NS(stamp=NS(sec=3, nanosec=5), frame_id="sonar_00"))


def test_messages_read_as_the_nodes_read_them():
    assert contract.reading(_range(math.inf)) == 6.5
    assert contract.reading(_range(-math.inf)) == 0.15
    assert math.isnan(contract.reading(_range(math.nan)))
    assert contract.bumper_pressed(_range(-math.inf, 0.0, 0.0))
    assert not contract.bumper_pressed(_range(math.inf, 0.0, 0.0))
    assert contract.bumper_pressed(_range(math.nan, 0.0, 0.0))  # fail safe
    assert contract.bumper_pressed(NS(data=True)) and not contract.bumper_pressed(NS(data=False))
    assert contract.stamp_ns(NS(sec=3, nanosec=5)) == 3_000_000_005
    idx = contract.FrameIndex(contract.sonar_frame_ids())
    assert idx("sonar_03") == 3 and idx("robot1/sonar_03") == 3 and idx("sonar_16") is None
    assert contract.state_of(NS(name=["som_state"], position=[4.0])) == 4
    assert contract.state_of(NS(name=["other"], position=[4.0])) is None
    assert contract.state_of(NS(name=[], position=[4.5])) is None


def test_sonar_frame_ids_errors_name_the_parameter():
    with pytest.raises(contract.ParamError, match="parameter sonar_frame_ids"):
        contract.sonar_frame_ids(explicit=["a"] * 16)
    with pytest.raises(contract.ParamError, match="parameter sonar_frame_format"):
        contract.sonar_frame_ids("sonar_%q")
    with pytest.raises(contract.ParamError, match="parameter sensor_qos"):
        contract.sensor_qos("fast", "lockstep")


def test_one_cycle_from_messages():
    asm = contract.make_assembler(contract.CycleConfig(), 0.3, extras=("bumper",))
    out = None
    for i in range(16):
        assert out is None
        out = contract.add_reading(asm, _range(1.0 + i), i)
    assert out is None  # the bumper of that stamp is still missing
    out = contract.add_extra(asm, _range(math.inf, 0.0, 0.0), "bumper", False)
    assert out is not None and out.ns == 3_000_000_005 and list(out.ranges) == [1.0 + i for i in range(16)]
