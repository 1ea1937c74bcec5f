"""Thin rclpy shells around the pure core (``sim``, ``encoder``, ``learner``, ``executor``).

Nodes only translate messages and parameters to and from :mod:`rlga_ros.core`; the topic contract is
in ``docs/TOPICS.md``. Shared helpers (parameters from core dataclasses, QoS, message conversion,
cycle assembly, the ``main()`` idiom) live in :mod:`.common`.
"""
