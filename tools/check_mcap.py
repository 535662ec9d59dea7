#!/usr/bin/env python3
"""Check an MCAP file of `wmra export` / `--mcap` against its JSONL record, with the official
Python readers (`mcap`, `mcap-protobuf-support`, `mcap-ros2-support`).

    check_mcap.py FILE.mcap RECORD.jsonl --dt DT [--truncated]

Every message of every channel is decoded. For each line of the record (or, with
--truncated, of the lines the file holds: a writer killed mid-file leaves its complete chunks,
read as a stream up to the first torn record) there is one `/wmra/plant_step`, one
`/joint_states` and one `/tf` message, in step order, with log time = publish time =
round(t * 1e9) (half away from zero, as Rust's `f64::round`) and t = step * dt bit for bit;
q, qd and tau equal the record's bits; `/tf` holds every frame of the chain, stamped with the
log time; `/scene` holds one message at time 0. A complete file also has its summary (chunk
indexes, statistics matching the counts), the URDF attachment and the URDF metadata.

Prints one JSON object (counts, frames, entities, the last tool position composed from
`/tf`, how reading ended) and exits 0, or prints what failed and exits 1.
"""

import argparse
import io
import json
import math
import struct
import sys
import xml.etree.ElementTree as ET

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

PLANT_STEP, JOINT_STATES, TF, SCENE = "/wmra/plant_step", "/joint_states", "/tf", "/scene"


class Failure(Exception):
    pass


def bits(x):
    return struct.pack("<d", x)


def same_bits(a, b):
    return len(a) == len(b) and all(bits(x) == bits(y) for x, y in zip(a, b))


def rust_round_ns(t):
    """round(t * 1e9) half away from zero, as Rust's `(t * 1e9).round() as u64` (t >= 0)."""
    x = t * 1e9
    f = math.floor(x)
    return int(f) + (1 if x - f >= 0.5 else 0)


def expect(cond, what):
    if not cond:
        raise Failure(what)


class NonSeekable(io.RawIOBase):
    """A file as a stream: the reader cannot seek to the summary and reads it linearly."""

    def __init__(self, f):
        self.f = f

    def readable(self):
        return True

    def readinto(self, b):
        data = self.f.read(len(b))
        b[: len(data)] = data
        return len(data)


def quat_mul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def rotate(q, v):
    p = quat_mul(quat_mul(q, (v[0], v[1], v[2], 0.0)), (-q[0], -q[1], -q[2], q[3]))
    return p[:3]


def compose(transforms):
    """The pose of the last child in the first parent, along the chain of transforms."""
    pos, rot = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)
    for tr in transforms:
        t = rotate(rot, (tr.translation.x, tr.translation.y, tr.translation.z))
        pos = (pos[0] + t[0], pos[1] + t[1], pos[2] + t[2])
        rot = quat_mul(rot, (tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w))
    return pos


def read_messages(path, truncated):
    decoders = [ProtobufDecoderFactory(), Ros2DecoderFactory()]
    out, ended = [], "end of file"
    with open(path, "rb") as f:
        if truncated:
            reader = make_reader(NonSeekable(f), decoder_factories=decoders)
        else:
            reader = make_reader(f, decoder_factories=decoders)
        try:
            for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
                out.append((schema, channel, message, decoded))
        except Exception as e:  # a torn chunk or record at the cut
            if not truncated:
                raise
            ended = f"{type(e).__name__}: {e}"
    return out, ended


def check(args):
    lines = [json.loads(l) for l in open(args.record) if l.strip()]
    expect(lines, f"{args.record}: no lines")
    messages, ended = read_messages(args.mcap, args.truncated)
    by_topic = {}
    for schema, channel, message, decoded in messages:
        expect(message.log_time == message.publish_time,
               f"{channel.topic} message {message.sequence}: log time {message.log_time} != publish time {message.publish_time}")
        by_topic.setdefault(channel.topic, []).append((schema, channel, message, decoded))
    expect(set(by_topic) <= {PLANT_STEP, JOINT_STATES, TF, SCENE}, f"unexpected topics {sorted(by_topic)}")
    steps = by_topic.get(PLANT_STEP, [])
    n = len(steps)
    if args.truncated:
        expect(n > 0, f"no complete chunk was read ({ended})")
    else:
        expect(n == len(lines), f"{PLANT_STEP}: {n} messages, the record has {len(lines)} lines")
    for topic in (JOINT_STATES, TF):
        got = len(by_topic.get(topic, []))
        expect(got == n, f"{topic}: {got} messages, {PLANT_STEP} has {n}")
    first = lines[0]["step"]
    expect(steps[0][3].state.step == first or not args.truncated or steps[0][3].state.step >= first,
           "first step")
    offset = steps[0][3].state.step - first
    expect(0 <= offset <= len(lines) - n, f"the file's steps {steps[0][3].state.step}.. are not in the record")
    names = None
    frames = None
    tool_last = None
    for topic in (PLANT_STEP, JOINT_STATES, TF):
        last = -1
        for i, (schema, channel, message, d) in enumerate(by_topic[topic]):
            line = lines[offset + i]
            k, t = line["step"], line["t"]
            ns = rust_round_ns(t)
            expect(bits(t) == bits(k * args.dt), f"line {k}: t = {t!r} is not step * dt = {k * args.dt!r}")
            expect(message.log_time == ns, f"{topic} step {k}: log time {message.log_time}, t = {t!r} is {ns} ns")
            expect(message.log_time > last, f"{topic} step {k}: log time {message.log_time} not after {last}")
            last = message.log_time
            if topic == PLANT_STEP:
                expect(schema.name == "wmra.v1.PlantStep", f"{topic}: schema {schema.name}")
                s = d.state
                expect(s.step == k and bits(s.t) == bits(t), f"{topic} step {k}: state step {s.step}, t {s.t!r}")
                for field, got in (("q", s.q), ("qd", s.qd), ("tau", d.tau)):
                    expect(same_bits(list(got), line[field]), f"{topic} step {k}: {field} {list(got)} != {line[field]}")
            elif topic == JOINT_STATES:
                expect(schema.name == "sensor_msgs/msg/JointState", f"{topic}: schema {schema.name}")
                stamp = d.header.stamp
                expect(stamp.sec * 1_000_000_000 + stamp.nanosec == ns, f"{topic} step {k}: stamp {stamp}")
                if names is None:
                    names = list(d.name)
                expect(list(d.name) == names and len(names) == len(line["q"]), f"{topic} step {k}: names {list(d.name)}")
                for field, got in (("q", d.position), ("qd", d.velocity), ("tau", d.effort)):
                    expect(same_bits(list(got), line[field]), f"{topic} step {k}: {field} {list(got)} != {line[field]}")
            else:
                expect(schema.name == "foxglove.FrameTransforms", f"{topic}: schema {schema.name}")
                pairs = [(tr.parent_frame_id, tr.child_frame_id) for tr in d.transforms]
                if frames is None:
                    frames = pairs
                expect(pairs == frames, f"{topic} step {k}: frames {pairs}, earlier {frames}")
                for j, tr in enumerate(d.transforms):
                    expect(tr.timestamp.seconds * 1_000_000_000 + tr.timestamp.nanos == ns,
                           f"{topic} step {k}: transform {tr.child_frame_id} stamped {tr.timestamp}")
                    if j > 0:
                        expect(tr.parent_frame_id == d.transforms[j - 1].child_frame_id,
                               f"{topic} step {k}: {tr.child_frame_id}'s parent {tr.parent_frame_id} is not the frame before it")
                    r = tr.rotation
                    expect(abs(r.x * r.x + r.y * r.y + r.z * r.z + r.w * r.w - 1.0) < 1e-12,
                           f"{topic} step {k}: {tr.child_frame_id} rotation not a unit quaternion")
                tool_last = compose(d.transforms)
    scene = by_topic.get(SCENE, [])
    expect(len(scene) == 1, f"{SCENE}: {len(scene)} messages, expected 1")
    schema, _, message, d = scene[0]
    expect(schema.name == "foxglove.SceneUpdate" and message.log_time == 0, f"{SCENE}: {schema.name} at {message.log_time}")
    entities = [e.id for e in d.entities]
    expect(all(e.frame_id == "chair" for e in d.entities), f"{SCENE}: frames {[e.frame_id for e in d.entities]}")
    expect(any(e.lines for e in d.entities) and any(e.cubes for e in d.entities), f"{SCENE}: no track line or no chair box")

    result = {
        "messages": {t: len(v) for t, v in sorted(by_topic.items())},
        "first_step": steps[0][3].state.step,
        "last_step": steps[-1][3].state.step,
        "joint_names": names,
        "frames": frames,
        "entities": entities,
        "tool_last": tool_last,
        "ended": ended,
    }
    if not args.truncated:
        with open(args.mcap, "rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            expect(summary is not None, "no summary section")
            expect(summary.chunk_indexes, "no chunk indexes")
            st = summary.statistics
            expect(st is not None and st.message_count == len(messages),
                   f"statistics: {st and st.message_count} messages, read {len(messages)}")
            by_id = {c.id: c.topic for c in summary.channels.values()}
            counts = {by_id[i]: c for i, c in st.channel_message_counts.items()}
            expect(counts == result["messages"], f"statistics per channel {counts} != {result['messages']}")
            attachments = list(reader.iter_attachments())
            metadata = list(reader.iter_metadata())
        urdf = [a for a in attachments if a.name == "robot_description.urdf"]
        if args.no_urdf:
            expect(not urdf, "a URDF attachment where the model has none")
        else:
            expect(len(urdf) == 1 and urdf[0].media_type == "application/xml", f"attachments {[(a.name, a.media_type) for a in attachments]}")
            text = urdf[0].data.decode()
            robot = ET.fromstring(text)
            links = {l.get("name") for l in robot.iter("link")}
            expect(robot.get("name") == "wmra", "the URDF's robot is not wmra")
            expect({"chair"} | {c for _, c in frames} <= links, f"frames {frames} not all URDF links {sorted(links)}")
            meta = [m for m in metadata if m.name == "robot_description"]
            expect(len(meta) == 1 and meta[0].metadata.get("urdf") == text, "metadata robot_description")
        result["chunks"] = len(summary.chunk_indexes)
        result["attachments"] = [a.name for a in attachments]
        result["metadata"] = [m.name for m in metadata]
    return result


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("mcap")
    p.add_argument("record")
    p.add_argument("--dt", type=float, required=True, help="the run's step, s")
    p.add_argument("--truncated", action="store_true", help="a file cut off mid-write: read it as a stream")
    p.add_argument("--no-urdf", action="store_true", help="the model has no URDF (a track with arcs)")
    args = p.parse_args()
    try:
        print(json.dumps(check(args)))
    except Failure as e:
        print(f"check_mcap: {args.mcap}: {e}", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
