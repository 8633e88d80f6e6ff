"""The payload-ctrl MAVLink dialect (XML) and its generated pymavlink module."""
