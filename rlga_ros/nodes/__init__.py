"""Thin rclpy shells around the pure core (``sim``, ``encoder``, ``learner``, ``executor``, ``offline_learner``).

Nodes only translate messages and parameters to and from :mod:`rlga_ros.core`; the topic contract is
:mod:`rlga_ros.core.contract` (ROS-free) and ``docs/TOPICS.md``. Shared helpers, one concept each:
:mod:`.parameters` (ROS parameters from core dataclasses), :mod:`.messages` (QoS profiles and message
builders), :mod:`.spinning` (the node base class and the ``main()`` idiom), :mod:`.diagnostics`,
:mod:`.markers`.
"""
