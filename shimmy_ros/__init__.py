"""shimmy_ros: a real-time wheel-shimmy test rig on ROS 2 (model, plant, controller, analysis)."""
__version__ = '0.1.0'
