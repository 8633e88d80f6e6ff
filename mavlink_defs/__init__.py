"""The payload-ctrl MAVLink dialect: ``payload_ctrl.xml`` and the pymavlink module made from it.

``python -m mavlink_defs.generate`` regenerates ``mavlink_defs/generated/payload_ctrl.py``.
"""
