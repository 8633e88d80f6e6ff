"""The arm's MAVLink side: the codec and transport (the only pymavlink users) and the component.

- :mod:`payload_ctrl.mavlink.adapter`: ``MavlinkCodec`` (bytes <-> events, sans-I/O) and
  ``MavlinkTransport`` (connection strings as pymavlink users know them);
- :mod:`payload_ctrl.mavlink.lean`: the codec's fast reader of plain MAVLink 2 datagrams, built
  on the generated dialect's tables (anything else goes through pymavlink);
- :mod:`payload_ctrl.mavlink.link`: ``MavlinkLink``, transport + codec + signing timestamp for
  the process's loop;
- :mod:`payload_ctrl.mavlink.component`: ``MavlinkComponent.step(now, event) -> outputs``, with
  :mod:`~payload_ctrl.mavlink.commands` (command parameters), :mod:`~payload_ctrl.mavlink.control`
  (who is in control),
  :mod:`~payload_ctrl.mavlink.params_protocol` (PARAM protocol) and
  :mod:`~payload_ctrl.mavlink.ids` (the numbers);
- :mod:`payload_ctrl.mavlink.messages`: the MAVLink-only events and outputs;
- :mod:`payload_ctrl.mavlink.status`: ``ArmStatusSnapshot``, what the core hands over to publish;
- :mod:`payload_ctrl.mavlink.params_iface`: ``ParamStore``, what the PARAM protocol serves;
- :mod:`payload_ctrl.mavlink.signing`: key file and persisted timestamp.

Importing this package does not import pymavlink; import the adapter module for that.
"""
