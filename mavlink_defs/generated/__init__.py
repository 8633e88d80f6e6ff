"""pymavlink module generated from ``mavlink_defs/payload_ctrl.xml``: do not edit, regenerate."""
