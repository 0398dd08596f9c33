"""rosbag2 files (MCAP and sqlite3) read and written without a ROS install, through ``rosbags``.

:mod:`~.reader` (:class:`BagReader`, :func:`bag_info`), :mod:`~.writer` (:class:`BagWriter`,
:func:`write_session`), :mod:`~.tf` (TF buffer and TF skeletons), :mod:`~.common` (:class:`BagError`,
:class:`BagTopics`, the typestore); the message conversions are :mod:`ocular_skill.messages`'.
"""
