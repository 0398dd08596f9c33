"""A complete MCAP bag with one message definition rosbags cannot parse (a topic the skill does not read) is read
with the stream reader, and the warning says so instead of calling the file truncated."""

from __future__ import annotations

import logging

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from ocular_skill.bag.reader import BagReader
from ocular_skill.bag.writer import BagWriter
from tests.test_bag import person, write_images


def test_a_complete_bag_with_an_unparseable_schema_is_not_called_truncated(tmp_path, caplog):
    with BagWriter(tmp_path / "good") as w:
        for i in range(3):
            write_images(w, 1.0 + i / 10)
            w.write_skeletons([person(i)], 1.0 + i / 10)
    (src,) = (tmp_path / "good").glob("*.mcap")
    bad = tmp_path / "bad.mcap"
    with open(src, "rb") as fi, open(bad, "wb") as fo:
        w = Writer(fo, compression=CompressionType.NONE)
        w.start(profile="ros2", library="test")
        schema = w.register_schema(name="my_msgs/msg/Status", encoding="ros2msg", data=b"string[<=] broken ###\n")
        w.add_message(channel_id=w.register_channel(topic="/robot/status", message_encoding="cdr", schema_id=schema),
                      log_time=0, data=b"\x00\x01\x00\x00", publish_time=0)
        schemas, channels = {}, {}
        for s, c, m in make_reader(fi).iter_messages():
            if s.id not in schemas:
                schemas[s.id] = w.register_schema(name=s.name, encoding=s.encoding, data=s.data)
            if c.id not in channels:
                channels[c.id] = w.register_channel(topic=c.topic, message_encoding=c.message_encoding,
                                                    schema_id=schemas[s.id], metadata=dict(c.metadata))
            w.add_message(channel_id=channels[c.id], log_time=m.log_time, data=m.data, publish_time=m.publish_time)
        w.finish()
    with caplog.at_level(logging.WARNING):
        got = [g.frame.stamp for g in BagReader(bad).frames()]
    assert got == [g.frame.stamp for g in BagReader(tmp_path / "good").frames()] and len(got) == 3
    assert "is complete but rosbags cannot open it (" in caplog.text and "truncated" not in caplog.text
