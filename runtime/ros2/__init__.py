"""ROS 2 on Zenoh without ROS 2: rmw_zenoh's wire format, for agents that meet ROS 2 nodes on the bus.

rmw_zenoh (ROS 2's Zenoh middleware) puts CDR samples with a 33-byte attachment on key expressions
that carry the type's hash, and announces nodes and endpoints by liveliness tokens (its
``docs/design.md``). ``names`` writes those keys and tokens, ``attachment`` the attachment,
``interfaces`` the CDR and type hashes (from rosbags, the ``ros2`` extra), and ``endpoints`` a
publisher and a subscriber on a plain Zenoh session. Nothing here knows the paper; the one thing
of a particular robot is the NAO driver's message definitions it ships (``definitions/``), which
rosbags' stores lack. docs/ros2.md says what was checked and how.
"""
