"""The arm's MAVLink side: the codec and transport (the only pymavlink users) and the component.

- :mod:`payload_ctrl.mavlink.adapter`: ``MavlinkCodec`` (bytes <-> events, sans-I/O), with
  :mod:`~payload_ctrl.mavlink.parser` (pymavlink's parser, our signature check),
  :mod:`~payload_ctrl.mavlink.decoders` (the decoder table) and
  :mod:`~payload_ctrl.mavlink.encoders` (one encoder per output);
- :mod:`payload_ctrl.mavlink.transport`: ``MavlinkTransport`` (connection strings as pymavlink
  users know them; raw bytes only);
- :mod:`payload_ctrl.mavlink.lean`: the codec's fast reader of plain MAVLink 2 datagrams, built
  on the generated dialect's tables (anything else goes through pymavlink);
- :mod:`payload_ctrl.mavlink.component`: ``MavlinkComponent.step(now, event) -> outputs``, a thin
  router over :mod:`~payload_ctrl.mavlink.vehicle_link` (our autopilot, the sysid latch),
  :mod:`~payload_ctrl.mavlink.command_table` (the COMMAND protocol),
  :mod:`~payload_ctrl.mavlink.publisher` (status, mirror, heartbeat, STATUSTEXT budget) and
  :mod:`~payload_ctrl.mavlink.params_protocol` (PARAM protocol), configured by
  :mod:`~payload_ctrl.mavlink.component_config`; with :mod:`~payload_ctrl.mavlink.commands`
  (command parameters), :mod:`~payload_ctrl.mavlink.control` (who is in control) and
  :mod:`~payload_ctrl.mavlink.ids` (the numbers);
- :mod:`payload_ctrl.mavlink.messages`: the MAVLink-only events and outputs;
- :mod:`payload_ctrl.mavlink.status`: ``ArmStatusSnapshot``, what the core hands over to publish;
- :mod:`payload_ctrl.mavlink.params_iface`: ``ParamStore``, what the PARAM protocol serves;
- :mod:`payload_ctrl.mavlink.signing`: key file and persisted timestamp.

Importing this package does not import pymavlink; the codec's and transport's modules do.
"""
