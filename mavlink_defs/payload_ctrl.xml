<?xml version="1.0"?>
<!--
  payload-ctrl MAVLink dialect: a drone-mounted 3-joint arm with an electro-permanent magnet.

  Regenerate the Python module with:  python -m mavlink_defs.generate
  (wire protocol 2.0; the output goes to mavlink_defs/generated/payload_ctrl.py).

  Version (<version>, MAVLINK_VERSION of a C build): 3. Without a <version> element mavgen takes
  2, so the dialect before it, whose PAYLOAD_MAGNET_ACTION_RELEASE was 2, is version 2; 3 moved
  release to 3, where no GRIPPER_ACTIONS value (2 is hold) can be misread.

  common.xml, standard.xml and minimal.xml next to this file are verbatim copies of the ones bundled
  with pymavlink 2.4.50, so that the include resolves from an installed package.

  Id choice (private ranges):
  - Messages 54100-54101: above 255 (MAVLink 2 only) and outside every allocated block
    (common 0-12999, ArduPilot 11000-11099, cubepilot 50000-50099, csAirLink 52000-52609,
    reserved 53000-53999, storm32/AVSSUAS 60000-60099).
  - Commands 47100-47104: outside common (0-39999, 42006, 42600, 43000-43099), ASLUAV (40000-40999),
    ArduPilot (42000-42999, 43005) and storm32/AVSSUAS (60000-60099).
  Custom messages do not cross an autopilot (it drops packets whose CRC_EXTRA it does not know);
  the commands do, inside COMMAND_LONG / COMMAND_INT. Everything a user needs works with the
  commands and standard messages; the two messages are the richer channel on direct links.
-->
<mavlink>
  <include>common.xml</include>
  <version>3</version>
  <enums>
    <enum name="PAYLOAD_ARM_STATE">
      <description>Arm state machine, driven by the board's status (payload_ctrl.core.events.ArmState).</description>
      <entry value="0" name="PAYLOAD_ARM_STATE_BOOTING">
        <description>Waiting for the first board status.</description>
      </entry>
      <entry value="1" name="PAYLOAD_ARM_STATE_PARKED">
        <description>At the parking pose.</description>
      </entry>
      <entry value="2" name="PAYLOAD_ARM_STATE_IDLE">
        <description>Standing still away from the parking pose.</description>
      </entry>
      <entry value="3" name="PAYLOAD_ARM_STATE_MOVING">
        <description>Moving to a goal.</description>
      </entry>
      <entry value="4" name="PAYLOAD_ARM_STATE_HOLDING">
        <description>Holding a point fixed against the vehicle's sway, or tracking a streamed target.</description>
      </entry>
      <entry value="5" name="PAYLOAD_ARM_STATE_FAULT">
        <description>The board or a servo reports a fault; motion commands are refused.</description>
      </entry>
    </enum>
    <enum name="PAYLOAD_MAGNET_STATE">
      <description>The magnet as the board reports it (payload_ctrl.core.events.MagnetState).</description>
      <entry value="0" name="PAYLOAD_MAGNET_STATE_OFF">
        <description>Demagnetised: holds nothing.</description>
      </entry>
      <entry value="1" name="PAYLOAD_MAGNET_STATE_MAGNETISING">
        <description>Magnetising cycle running.</description>
      </entry>
      <entry value="2" name="PAYLOAD_MAGNET_STATE_ON">
        <description>Magnetised: holds a load without power.</description>
      </entry>
      <entry value="3" name="PAYLOAD_MAGNET_STATE_DEMAGNETISING">
        <description>Demagnetising cycle running.</description>
      </entry>
      <entry value="4" name="PAYLOAD_MAGNET_STATE_UNKNOWN">
        <description>Not reported yet.</description>
      </entry>
    </enum>
    <enum name="PAYLOAD_MAGNET_ACTION">
      <description>What to do with the magnet after a move arrives (payload_ctrl.core.events.MagnetAction). No value means release here and hold in MAV_CMD_DO_GRIPPER's GRIPPER_ACTIONS (0 release, 1 grab, 2 hold): 2 is not an action, a move with it is DENIED (OUT_OF_RANGE). Dialect version 3; before it (no version) release was 2.</description>
      <entry value="0" name="PAYLOAD_MAGNET_ACTION_KEEP">
        <description>Leave the magnet as it is (also the meaning of an unset parameter: 0 or NaN). GRIPPER_ACTION_RELEASE's 0 thus reads as keep: it never drops a load.</description>
      </entry>
      <entry value="1" name="PAYLOAD_MAGNET_ACTION_GRAB">
        <description>Magnetise after arrival (GRIPPER_ACTION_GRAB's number too).</description>
      </entry>
      <entry value="3" name="PAYLOAD_MAGNET_ACTION_RELEASE">
        <description>Demagnetise after arrival (a number GRIPPER_ACTIONS does not use).</description>
      </entry>
    </enum>
    <enum name="PAYLOAD_REFUSAL">
      <description>Why a request or target was refused (payload_ctrl.core.events.Refusal).</description>
      <entry value="0" name="PAYLOAD_REFUSAL_NONE">
        <description>Nothing refused.</description>
      </entry>
      <entry value="1" name="PAYLOAD_REFUSAL_NOT_FINITE">
        <description>A number was NaN or infinite.</description>
      </entry>
      <entry value="2" name="PAYLOAD_REFUSAL_OUT_OF_RANGE">
        <description>A number was outside its allowed range.</description>
      </entry>
      <entry value="3" name="PAYLOAD_REFUSAL_UNKNOWN_FRAME">
        <description>The frame is not one of PAYLOAD_FRAME.</description>
      </entry>
      <entry value="4" name="PAYLOAD_REFUSAL_OUT_OF_REACH">
        <description>The point is farther than the arm reaches.</description>
      </entry>
      <entry value="5" name="PAYLOAD_REFUSAL_JOINT_LIMIT">
        <description>Every solution violates a joint limit.</description>
      </entry>
      <entry value="6" name="PAYLOAD_REFUSAL_WORK_REGION">
        <description>Every solution leaves the work region.</description>
      </entry>
      <entry value="7" name="PAYLOAD_REFUSAL_STALE_ATTITUDE">
        <description>The vehicle's attitude is too old to correct for tilt.</description>
      </entry>
      <entry value="8" name="PAYLOAD_REFUSAL_TILT_LIMIT">
        <description>The vehicle is tilted beyond the limit.</description>
      </entry>
      <entry value="9" name="PAYLOAD_REFUSAL_NO_POSITION">
        <description>A LOCAL_NED target needs the vehicle's position (LOCAL_POSITION_NED), which is missing or stale.</description>
      </entry>
      <entry value="10" name="PAYLOAD_REFUSAL_BOARD_FAULT">
        <description>The board reports a fault.</description>
      </entry>
      <entry value="11" name="PAYLOAD_REFUSAL_BOARD_REFUSED">
        <description>The board refused the command.</description>
      </entry>
      <entry value="12" name="PAYLOAD_REFUSAL_NOT_IN_CONTROL">
        <description>The sender does not hold control of the arm.</description>
      </entry>
      <entry value="13" name="PAYLOAD_REFUSAL_BUSY">
        <description>A conflicting action is running.</description>
      </entry>
      <entry value="14" name="PAYLOAD_REFUSAL_TIMEOUT">
        <description>The action did not finish in time.</description>
      </entry>
      <entry value="15" name="PAYLOAD_REFUSAL_MISSED">
        <description>A grab aimed at a tracked target: the magnet, on, was never on the target by the arm's estimate within the grab's time (it is on, holding nothing as far as the arm can tell); another grab is judged anew, the magnet kept on, while the target is tracked, and refused with this otherwise until a release turns the magnet off.</description>
      </entry>
    </enum>
    <enum name="PAYLOAD_FRAME">
      <description>Frames a target can be given in. The values are the MAV_FRAME numbers of the same frames, so COMMAND_INT's frame field and COMMAND_LONG's param 1 use one vocabulary.</description>
      <entry value="1" name="PAYLOAD_FRAME_LOCAL_NED">
        <description>MAV_FRAME_LOCAL_NED: a point in the autopilot's local NED frame (m); needs LOCAL_POSITION_NED.</description>
      </entry>
      <entry value="12" name="PAYLOAD_FRAME_BODY_FRD">
        <description>MAV_FRAME_BODY_FRD: the arm base frame (X forward, Y right, Z down), fixed to the vehicle body (m). The default when the frame is unset (0 or NaN in COMMAND_LONG).</description>
      </entry>
      <entry value="20" name="PAYLOAD_FRAME_LEVEL">
        <description>MAV_FRAME_LOCAL_FRD: gravity- and heading-aligned, origin at the arm base (m): the body frame rotated back by roll and pitch.</description>
      </entry>
    </enum>
    <enum name="PAYLOAD_STATUS_FLAGS" bitmask="true">
      <description>Health and mode bits of PAYLOAD_ARM_STATUS.flags (and the PC_FLAGS NAMED_VALUE_INT mirror).</description>
      <entry value="1" name="PAYLOAD_STATUS_FLAGS_BOARD_LINK_OK">
        <description>A board status arrived within the board timeout.</description>
      </entry>
      <entry value="2" name="PAYLOAD_STATUS_FLAGS_ATTITUDE_OK">
        <description>The vehicle's attitude is fresh enough to correct for tilt.</description>
      </entry>
      <entry value="4" name="PAYLOAD_STATUS_FLAGS_POSITION_OK">
        <description>The vehicle's local position is fresh (LOCAL_NED targets possible).</description>
      </entry>
      <entry value="8" name="PAYLOAD_STATUS_FLAGS_CONTROLLED">
        <description>A sender holds control of the arm (controller_sysid / controller_compid).</description>
      </entry>
      <entry value="16" name="PAYLOAD_STATUS_FLAGS_TRACKING">
        <description>A hold or a streamed target is being followed.</description>
      </entry>
      <entry value="32" name="PAYLOAD_STATUS_FLAGS_SERVO_ERROR">
        <description>A servo reports an error (overload, overheating, voltage).</description>
      </entry>
      <entry value="64" name="PAYLOAD_STATUS_FLAGS_BOARD_FAULT">
        <description>The board reports a fault.</description>
      </entry>
      <entry value="128" name="PAYLOAD_STATUS_FLAGS_SIGNING_REQUIRED">
        <description>Unsigned MAVLink packets are refused.</description>
      </entry>
      <entry value="256" name="PAYLOAD_STATUS_FLAGS_GRAB_MISSED">
        <description>A grab missed its target (PAYLOAD_REFUSAL_MISSED): the magnet is on and holds nothing as far as the arm can tell; a grab with the target tracked is judged anew; any other is refused until a release turns it off.</description>
      </entry>
      <entry value="512" name="PAYLOAD_STATUS_FLAGS_ON_TARGET">
        <description>An intercept runs, its latest re-solve found a goal on the target itself (never only part of the way), and its re-solves have found such goals for a while in all over the last moments (docs/missions.md): a grab now magnetises at once. A capture script waits for it before its grab: a vehicle still closing on the object passes it through the arm's room once, in a few tenths of a second.</description>
      </entry>
    </enum>
    <enum name="PAYLOAD_CONTROL_ACTION">
      <description>Param 1 of MAV_CMD_PAYLOAD_CONTROL.</description>
      <entry value="1" name="PAYLOAD_CONTROL_ACTION_TAKE">
        <description>Take control of the arm for the sender.</description>
      </entry>
      <entry value="2" name="PAYLOAD_CONTROL_ACTION_RELEASE">
        <description>Give control back (only the controller can).</description>
      </entry>
    </enum>
    <enum name="MAV_CMD">
      <entry value="47100" name="MAV_CMD_PAYLOAD_MOVE" hasLocation="false" isDestination="false">
        <description>Move the magnet to a point, then apply a magnet action. Answered with IN_PROGRESS (with progress) until the arm arrives, then ACCEPTED or FAILED. COMMAND_INT: the frame field gives the frame, x and y are metres * 1e4, param 1 is ignored.</description>
        <param index="1" label="Frame" enum="PAYLOAD_FRAME">Frame of the point (COMMAND_LONG only). 0 or NaN: PAYLOAD_FRAME_BODY_FRD.</param>
        <param index="2" label="Magnet" enum="PAYLOAD_MAGNET_ACTION">Magnet action after arrival. 0 or NaN: keep.</param>
        <param index="3">Empty</param>
        <param index="4">Empty</param>
        <param index="5" label="X" units="m">X of the point.</param>
        <param index="6" label="Y" units="m">Y of the point.</param>
        <param index="7" label="Z" units="m">Z of the point.</param>
      </entry>
      <entry value="47101" name="MAV_CMD_PAYLOAD_HOLD" hasLocation="false" isDestination="false">
        <description>Move the magnet to a point and hold it fixed in the level frame against the vehicle's sway until another command ends it. ACKs and parameters as MAV_CMD_PAYLOAD_MOVE (ACCEPTED once the point is reached).</description>
        <param index="1" label="Frame" enum="PAYLOAD_FRAME">Frame of the point (COMMAND_LONG only). 0 or NaN: PAYLOAD_FRAME_BODY_FRD.</param>
        <param index="2" label="Magnet" enum="PAYLOAD_MAGNET_ACTION">Magnet action after arrival. 0 or NaN: keep.</param>
        <param index="3">Empty</param>
        <param index="4">Empty</param>
        <param index="5" label="X" units="m">X of the point.</param>
        <param index="6" label="Y" units="m">Y of the point.</param>
        <param index="7" label="Z" units="m">Z of the point.</param>
      </entry>
      <entry value="47102" name="MAV_CMD_PAYLOAD_PARK" hasLocation="false" isDestination="false">
        <description>Move to the parking pose; the magnet is left as it is. IN_PROGRESS, then ACCEPTED or FAILED.</description>
        <param index="1">Empty</param>
        <param index="2">Empty</param>
        <param index="3">Empty</param>
        <param index="4">Empty</param>
        <param index="5">Empty</param>
        <param index="6">Empty</param>
        <param index="7">Empty</param>
      </entry>
      <entry value="47103" name="MAV_CMD_PAYLOAD_STOP" hasLocation="false" isDestination="false">
        <description>Stop where the arm is now, ending any move, hold or tracking; the magnet is left as it is. Accepted from any sender (a safety action), also when another sender holds control.</description>
        <param index="1">Empty</param>
        <param index="2">Empty</param>
        <param index="3">Empty</param>
        <param index="4">Empty</param>
        <param index="5">Empty</param>
        <param index="6">Empty</param>
        <param index="7">Empty</param>
      </entry>
      <entry value="47104" name="MAV_CMD_PAYLOAD_CONTROL" hasLocation="false" isDestination="false">
        <description>Take or release control of the arm (the gimbal protocol v2 pattern). While a sender holds control, motion commands and targets from anyone else get MAV_RESULT 10 (NOT_IN_CONTROL). Control lapses when nothing has been heard from the controller for the control timeout.</description>
        <param index="1" label="Action" enum="PAYLOAD_CONTROL_ACTION">Take or release.</param>
        <param index="2" label="Take over" minValue="0" maxValue="1" increment="1">1: take control even if another sender holds it. 0 or NaN: take only when free.</param>
        <param index="3">Empty</param>
        <param index="4">Empty</param>
        <param index="5">Empty</param>
        <param index="6">Empty</param>
        <param index="7">Empty</param>
      </entry>
    </enum>
    <!-- Standard common.xml enums and messages that pymavlink 2.4.50's common.xml lacks, copied
         verbatim from mavlink/mavlink's common.xml (the component metadata and events
         protocols), so that the component can serve them: same names, ids and fields, so the
         same CRC_EXTRA as every other implementation. Drop them here once the pinned pymavlink's
         common.xml has them (mavgen refuses a duplicate id). -->
    <enum name="COMP_METADATA_TYPE">
      <description>Supported component metadata types. These are used in the "general" metadata file returned by COMPONENT_METADATA to provide information about supported metadata types. The types are not used directly in MAVLink messages.</description>
      <entry value="0" name="COMP_METADATA_TYPE_GENERAL">
        <description>General information about the component. General metadata includes information about other metadata types supported by the component. Files of this type must be supported, and must be downloadable from vehicle using a MAVLink FTP URI.</description>
      </entry>
      <entry value="1" name="COMP_METADATA_TYPE_PARAMETER">
        <description>Parameter meta data.</description>
      </entry>
      <entry value="2" name="COMP_METADATA_TYPE_COMMANDS">
        <description>Meta data that specifies which commands and command parameters the vehicle supports. (WIP)</description>
      </entry>
      <entry value="3" name="COMP_METADATA_TYPE_PERIPHERALS">
        <description>Meta data that specifies external non-MAVLink peripherals.</description>
      </entry>
      <entry value="4" name="COMP_METADATA_TYPE_EVENTS">
        <description>Meta data for the events interface.</description>
      </entry>
      <entry value="5" name="COMP_METADATA_TYPE_ACTUATORS">
        <description>Meta data for actuator configuration (motors, servos and vehicle geometry) and testing.</description>
      </entry>
    </enum>
    <enum name="MAV_EVENT_ERROR_REASON">
      <description>Reason for an event error response.</description>
      <entry value="0" name="MAV_EVENT_ERROR_REASON_UNAVAILABLE">
        <description>The requested event is not available (anymore).</description>
      </entry>
    </enum>
    <enum name="MAV_EVENT_CURRENT_SEQUENCE_FLAGS" bitmask="true">
      <description>Flags for CURRENT_EVENT_SEQUENCE.</description>
      <entry value="1" name="MAV_EVENT_CURRENT_SEQUENCE_FLAGS_RESET">
        <description>A sequence reset has happened (e.g. vehicle reboot).</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="54100" name="PAYLOAD_ARM_TARGET">
      <description>A streamed target for the arm (e.g. from a vision node at 10-50 Hz): the arm tracks it and holds or intercepts it. Direct links only (an autopilot drops it): through an autopilot use MAV_CMD_PAYLOAD_HOLD.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Vehicle time of the measurement (time since the autopilot's boot); 0 if unknown.</field>
      <field type="uint8_t" name="target_system">System ID of the arm.</field>
      <field type="uint8_t" name="target_component">Component ID of the arm (0: any).</field>
      <field type="uint8_t" name="frame" enum="PAYLOAD_FRAME">Frame of position and velocity.</field>
      <field type="float" name="x" units="m">X of the target.</field>
      <field type="float" name="y" units="m">Y of the target.</field>
      <field type="float" name="z" units="m">Z of the target.</field>
      <field type="float" name="vx" units="m/s">X velocity of the target; NaN if unknown.</field>
      <field type="float" name="vy" units="m/s">Y velocity of the target; NaN if unknown.</field>
      <field type="float" name="vz" units="m/s">Z velocity of the target; NaN if unknown.</field>
    </message>
    <message id="54101" name="PAYLOAD_ARM_STATUS">
      <description>Arm and magnet status, sent at the status rate (default 10 Hz). Unknown values are NaN. Direct links only: through an autopilot the same content is mirrored in NAMED_VALUE_INT / NAMED_VALUE_FLOAT / DEBUG_VECT (see docs/mavlink.md).</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Time since the component started.</field>
      <field type="uint8_t" name="arm_state" enum="PAYLOAD_ARM_STATE">Arm state.</field>
      <field type="uint8_t" name="magnet_state" enum="PAYLOAD_MAGNET_STATE">Magnet state as the board reports it.</field>
      <field type="uint32_t" name="flags" enum="PAYLOAD_STATUS_FLAGS" display="bitmask">Health and mode bits.</field>
      <field type="float[3]" name="joints">Measured joint angles J1, J2, J3 (rad; no units attribute on the arrays in rad: docs/mavlink.md, "mavlogdump").</field>
      <field type="float[3]" name="joints_goal">Goal joint angles J1, J2, J3 (rad, as joints); NaN when there is no goal.</field>
      <field type="float[3]" name="end_effector" units="m">End-effector (magnet) position in the arm base frame (BODY_FRD).</field>
      <field type="float" name="phi_c" units="rad">Corrected ground angle phi_c in force (thesis eq. 3.25 corrected for tilt).</field>
      <field type="uint32_t" name="refusal_count">Requests and targets refused since start.</field>
      <field type="uint32_t" name="error_count">Board and servo errors since start.</field>
      <field type="uint8_t" name="last_refusal" enum="PAYLOAD_REFUSAL">Reason of the latest refusal.</field>
      <field type="uint16_t" name="board_age_ms" units="ms">Age of the latest board status; 65535 if none or older.</field>
      <field type="uint16_t" name="attitude_age_ms" units="ms">Age of the latest vehicle attitude; 65535 if none or older.</field>
      <field type="uint8_t" name="controller_sysid">System ID of the sender in control; 0 if none.</field>
      <field type="uint8_t" name="controller_compid">Component ID of the sender in control; 0 if none.</field>
      <field type="uint32_t" name="link_drop_count">MAVLink packets dropped since start (bad CRC, unknown id, refused signature, garbage).</field>
      <extensions/>
      <field type="float" name="roll" units="rad">Vehicle roll of the filtered attitude the level frame is turned with; NaN when there is none (stale or absent).</field>
      <field type="float" name="pitch" units="rad">Vehicle pitch of the same attitude; NaN when there is none.</field>
    </message>
    <!-- Standard messages copied from mavlink/mavlink common.xml (see the enums above). -->
    <message id="397" name="COMPONENT_METADATA">
      <description>
        Component metadata message, which may be requested using MAV_CMD_REQUEST_MESSAGE.

        This contains the MAVLink FTP URI and CRC for the component's general metadata file.
        The file must be hosted on the component, and may be xz compressed.
        The file CRC can be used for file caching.

        The general metadata file can be read to get the locations of other metadata files (COMP_METADATA_TYPE) and translations, which may be hosted either on the vehicle or the internet.
        For more information see: https://mavlink.io/en/services/component_information.html.

        Note: Camera components should use CAMERA_INFORMATION instead, and autopilots may use both this message and AUTOPILOT_VERSION.
      </description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Timestamp (time since system boot).</field>
      <field type="uint32_t" name="file_crc">CRC32 of the general metadata file.</field>
      <field type="char[100]" name="uri">MAVLink FTP URI for the general metadata file (COMP_METADATA_TYPE_GENERAL), which may be compressed with xz. The file contains general component metadata, and may contain URI links for additional metadata (see COMP_METADATA_TYPE). The information is static from boot, and may be generated at compile time. The string needs to be zero terminated.</field>
    </message>
    <message id="410" name="EVENT">
      <wip/>
      <!-- This message is work-in-progress and it can therefore change. It should NOT be used in stable production environments. -->
      <description>Event message. Each new event from a particular component gets a new sequence number. The same message might be sent multiple times if (re-)requested. Most events are broadcast, some can be specific to a target component (as receivers keep track of the sequence for missed events, all events need to be broadcast. Thus we use destination_component instead of target_component).</description>
      <field type="uint8_t" name="destination_component">Component ID</field>
      <field type="uint8_t" name="destination_system">System ID</field>
      <field type="uint32_t" name="id">Event ID (as defined in the component metadata)</field>
      <field type="uint32_t" name="event_time_boot_ms" units="ms">Timestamp (time since system boot when the event happened).</field>
      <field type="uint16_t" name="sequence">Sequence number.</field>
      <field type="uint8_t" name="log_levels">Log levels: 4 bits MSB: internal (for logging purposes), 4 bits LSB: external. Levels: Emergency = 0, Alert = 1, Critical = 2, Error = 3, Warning = 4, Notice = 5, Info = 6, Debug = 7, Protocol = 8, Disabled = 9</field>
      <field type="uint8_t[40]" name="arguments">Arguments (depend on event ID).</field>
    </message>
    <message id="411" name="CURRENT_EVENT_SEQUENCE">
      <wip/>
      <!-- This message is work-in-progress and it can therefore change. It should NOT be used in stable production environments. -->
      <description>Regular broadcast for the current latest event sequence number for a component. This is used to check for dropped events.</description>
      <field type="uint16_t" name="sequence">Sequence number.</field>
      <field type="uint8_t" name="flags" enum="MAV_EVENT_CURRENT_SEQUENCE_FLAGS">Flag bitset.</field>
    </message>
    <message id="412" name="REQUEST_EVENT">
      <wip/>
      <!-- This message is work-in-progress and it can therefore change. It should NOT be used in stable production environments. -->
      <description>Request one or more events to be (re-)sent. If first_sequence==last_sequence, only a single event is requested. Note that first_sequence can be larger than last_sequence (because the sequence number can wrap). Each sequence will trigger an EVENT or EVENT_ERROR response.</description>
      <field type="uint8_t" name="target_system">System ID</field>
      <field type="uint8_t" name="target_component">Component ID</field>
      <field type="uint16_t" name="first_sequence">First sequence number of the requested event.</field>
      <field type="uint16_t" name="last_sequence">Last sequence number of the requested event.</field>
    </message>
    <message id="413" name="RESPONSE_EVENT_ERROR">
      <wip/>
      <!-- This message is work-in-progress and it can therefore change. It should NOT be used in stable production environments. -->
      <description>Response to a REQUEST_EVENT in case of an error (e.g. the event is not available anymore).</description>
      <field type="uint8_t" name="target_system">System ID</field>
      <field type="uint8_t" name="target_component">Component ID</field>
      <field type="uint16_t" name="sequence">Sequence number.</field>
      <field type="uint16_t" name="sequence_oldest_available">Oldest Sequence number that is still available after the sequence set in REQUEST_EVENT.</field>
      <field type="uint8_t" name="reason" enum="MAV_EVENT_ERROR_REASON">Error reason.</field>
    </message>
  </messages>
</mavlink>
