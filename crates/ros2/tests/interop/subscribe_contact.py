"""An independent DDS subscriber (Eclipse Cyclone DDS, not ncasense's rustdds) for the ROS 2
topic /ncasense/contact, with the ROS 2 IDL types declared here, as a ROS 2 node without ROS
would declare them.

Usage: subscribe_contact.py DOMAIN TOPIC QUIET_S MAX_S
Prints "ready" once the reader exists, then one JSON line per sample; exits QUIET_S seconds
after the last sample (MAX_S at most).
"""
import json
import sys
import time
from dataclasses import dataclass

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import float64, int32, uint32
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64
    y: float64
    z: float64


@dataclass
class PointStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PointStamped_"):
    header: Header
    point: Point


def main():
    domain, topic_name, quiet_s, max_s = int(sys.argv[1]), sys.argv[2], float(sys.argv[3]), float(sys.argv[4])
    participant = DomainParticipant(domain)
    topic = Topic(participant, topic_name, PointStamped)
    # Best effort matches the sensor-data writer; keep every sample that arrives.
    reader = DataReader(participant, topic, qos=Qos(Policy.Reliability.BestEffort, Policy.History.KeepAll))
    print("ready", flush=True)
    start = time.monotonic()
    last = None
    while True:
        now = time.monotonic()
        if now - start > max_s or (last is not None and now - last > quiet_s):
            break
        samples = reader.take(N=100)
        if not samples:
            time.sleep(0.005)
            continue
        last = time.monotonic()
        for s in samples:
            print(json.dumps({
                "x": s.point.x, "y": s.point.y, "z": s.point.z,
                "sec": s.header.stamp.sec, "nanosec": s.header.stamp.nanosec,
                "frame_id": s.header.frame_id,
            }), flush=True)


if __name__ == "__main__":
    main()
