<?xml version="1.0"?>
<!-- tdcr: the MAVLink 2 dialect between the host and the segment controllers of a tendon-driven
     continuum robot. It is the only definition of these messages: C (firmware), Python (host)
     and docs/protocol.md are all generated from it by protocol/generate.py and
     protocol/make_docs.py.

     Id block (chosen to collide with nothing in pymavlink's all.xml, see docs/protocol.md):
       messages 31100 - 31199, commands (MAV_CMD entries) 31100 - 31199.
     Names: messages TDCR_*, enums TDCR_*, commands MAV_CMD_TDCR_* (the dialect hash relies on
     these prefixes, and generate.py enforces them).

     Conventions for every message:
       - lengths in m, speeds in m/s, times in us on the controller's clock (microseconds since
         the controller booted; the host maps its own clock to it with TIMESYNC);
       - `segment` is the robot-wide segment index, 0 = the segment at the base. A controller
         with 6 actuators drives two consecutive segments and sends one message per segment;
       - arrays [3] are indexed by the tendon of the segment, in the order of the tendon angles
         reported in TDCR_SEGMENT_INFO (default 90, 210, 330 deg).
-->
<mavlink>
  <include>common.xml</include>
  <enums>
    <enum name="TDCR_CONTROLLER_STATE">
      <description>State of a segment controller's state machine (one per controller, shared by the segments it drives). Also sent as HEARTBEAT.custom_mode. Actuator outputs are off in every state except HOMING and ARMED.</description>
      <entry value="0" name="TDCR_CONTROLLER_STATE_BOOT">
        <description>Starting up: loading parameters, checking the encoders. Outputs off. Leaves by itself for DISARMED (or FAULT when a check fails); nothing to do.</description>
      </entry>
      <entry value="1" name="TDCR_CONTROLLER_STATE_DISARMED">
        <description>Idle and safe: outputs off, setpoints are rejected. Arm with MAV_CMD_COMPONENT_ARM_DISARM (param1 = 1) once homed, or home with MAV_CMD_TDCR_HOME.</description>
      </entry>
      <entry value="2" name="TDCR_CONTROLLER_STATE_HOMING">
        <description>Running the homing procedure of MAV_CMD_TDCR_HOME. Returns to DISARMED with TDCR_FAULT_NOT_HOMED cleared when done, or goes to FAULT.</description>
      </entry>
      <entry value="3" name="TDCR_CONTROLLER_STATE_ARMED">
        <description>Closed-loop control: cables follow the timed setpoints of TDCR_CABLE_SETPOINT. Without a valid setpoint for the watchdog timeout the controller holds position, then disarms with TDCR_FAULT_WATCHDOG_EXPIRED. Only the commander (the host, by system and component id, that armed it) may send setpoints, disarm, or set parameters; anyone may e-stop (docs/protocol.md, "One commander").</description>
      </entry>
      <entry value="4" name="TDCR_CONTROLLER_STATE_FAULT">
        <description>A latched fault (see the fault flags) stopped the outputs. Remove the cause, then send MAV_CMD_TDCR_CLEAR_FAULTS; the controller goes to DISARMED.</description>
      </entry>
      <entry value="5" name="TDCR_CONTROLLER_STATE_ESTOP">
        <description>Emergency stop by MAV_CMD_TDCR_ESTOP or the hardware e-stop input: outputs off at once, every command but CLEAR_FAULTS, ESTOP and reboot is refused. Make the robot safe, then send MAV_CMD_TDCR_CLEAR_FAULTS to return to DISARMED.</description>
      </entry>
    </enum>
    <enum name="TDCR_FAULT" bitmask="true">
      <description>Fault and condition flags of a controller (bitmask). Latched faults stay set until MAV_CMD_TDCR_CLEAR_FAULTS clears them and their cause is gone; a latched fault while ARMED or HOMING stops the outputs and enters FAULT. Every new fault is also announced once with a STATUSTEXT naming the segment and actuator.</description>
      <entry value="1" name="TDCR_FAULT_WATCHDOG_EXPIRED">
        <description>Latched. Armed, and no valid setpoint arrived within the watchdog timeout (parameter, default 200 ms): the controller held position, then disarmed. Remedy: check the link and that the host streams setpoints fast enough for the timeout; clear faults and re-arm.</description>
      </entry>
      <entry value="2" name="TDCR_FAULT_ENCODER_STALL">
        <description>Latched. An actuator was driven above the stall duty but its encoder did not move for the stall time: jammed actuator, end stop, broken encoder wire or no motor power. Remedy: check the actuator, its supply and encoder cable; clear faults.</description>
      </entry>
      <entry value="4" name="TDCR_FAULT_ENCODER_JUMP">
        <description>Latched. An encoder changed by more counts in one control tick than the actuator can physically move: electrical noise, a loose connector or a counter reset. The position is no longer trusted, so TDCR_FAULT_NOT_HOMED is set too. Remedy: check the encoder wiring and shielding; clear faults and home again.</description>
      </entry>
      <entry value="8" name="TDCR_FAULT_STROKE_LIMIT">
        <description>Latched. An actuator's measured position went beyond a soft stroke limit (parameters, default 0 - 150 mm) while it was driven further outward; it was stopped. This check trusts the encoder: a reversed encoder is caught by TDCR_FAULT_FOLLOWING_ERROR and TDCR_FAULT_ENCODER_DIRECTION instead. Remedy: command cable lengths within the limits (the host's inverse kinematics should never ask for them: report it), check the zero offsets; clear faults.</description>
      </entry>
      <entry value="16" name="TDCR_FAULT_SETPOINT_INVALID">
        <description>Latched. A setpoint was rejected: NaN or infinite value, a length outside the cable limits, a velocity (or a speed implied by two queued points) above the speed limit, a target time further ahead than SP_LEAD_MAX_MS, or a segment index this controller does not drive. (A setpoint that arrives more than SP_LATE_MAX_MS after its time, or finds the queue full, is dropped and counted in TDCR_CONTROLLER_STATUS.setpoints_dropped instead: its timing, not its content, is wrong, and ignoring it moves nothing.) The robot did not move on it; the count is in TDCR_CONTROLLER_STATUS.setpoints_rejected and a STATUSTEXT says why. Remedy: fix the host's trajectory; clear faults.</description>
      </entry>
      <entry value="32" name="TDCR_FAULT_PARAM_STORE_CORRUPT">
        <description>Latched. No valid parameter set was found in flash at boot (bad magic, version or CRC in both copies): the controller runs with default parameters. Remedy: set the parameters again and save them with MAV_CMD_PREFLIGHT_STORAGE (param1 = 1); clear faults.</description>
      </entry>
      <entry value="64" name="TDCR_FAULT_OVERCURRENT">
        <description>Reserved for boards with current sensing: an actuator drew more than its current limit and was switched off. Remedy: check for a mechanical block or a short; clear faults. Never set by boards without current sensing.</description>
      </entry>
      <entry value="128" name="TDCR_FAULT_LOOP_OVERRUN">
        <description>Latched. A control tick started later than LOOP_OVR_US (default: the control period) after it was due, or ended later than that, so timing can no longer be guaranteed; the worst cases are in TDCR_CONTROLLER_STATUS.tick_late_max and loop_time_max. Remedy: lower the telemetry rate or the actuator count per controller; report it if it happens at the defaults; clear faults.</description>
      </entry>
      <entry value="256" name="TDCR_FAULT_NOT_HOMED">
        <description>Condition, not latched: the actuator positions are not referenced (after boot or an encoder jump), so arming is refused. Remedy: run MAV_CMD_TDCR_HOME; cleared when homing succeeds.</description>
      </entry>
      <entry value="512" name="TDCR_FAULT_HW_WATCHDOG_RESET">
        <description>Latched. The last reset was caused by the hardware watchdog: the firmware hung or a tick ran far too long. Remedy: report it with the firmware version (unless it was the test command MAV_CMD_TDCR_TEST_HANG); clear faults.</description>
      </entry>
      <entry value="1024" name="TDCR_FAULT_CONFIG_INVALID">
        <description>The parameters are inconsistent (e.g. an actuator count other than 3 or 6, a lower stroke limit above the upper one, a home length outside the stroke, a stall duty above the homing duty): set while the inconsistency lasts, and latched when found at boot (the controller then starts in FAULT). Arming and homing are refused meanwhile, with a STATUSTEXT naming the rule. Remedy: correct the parameters named in the STATUSTEXT (PARAM_SET refuses values that break a cross-check and says which); save; clear faults.</description>
      </entry>
      <entry value="2048" name="TDCR_FAULT_HOMING_FAILED">
        <description>Latched. Homing did not reach its end stop within the homing travel and time (parameters): the actuator did not move, moved the wrong way, or its end stop is missing. TDCR_FAULT_NOT_HOMED stays set. Remedy: check that the actuator moves and the direction (sign) parameter; clear faults and home again.</description>
      </entry>
      <entry value="4096" name="TDCR_FAULT_PARAM_STORE_WRITE">
        <description>Latched. Saving the parameters (MAV_CMD_PREFLIGHT_STORAGE) failed to erase, write or verify a flash page; the previous good copy is kept and used at the next boot. Remedy: save again; if it keeps failing the flash is worn or the board faulty: replace it.</description>
      </entry>
      <entry value="8192" name="TDCR_FAULT_ESTOP">
        <description>Latched. An emergency stop was commanded (MAV_CMD_TDCR_ESTOP, from any host) or the board's hardware e-stop input is asserted; the controller is in ESTOP with its outputs and the driver-enable line off. Remedy: make the robot safe, release the e-stop button, then send MAV_CMD_TDCR_CLEAR_FAULTS (refused while the input is still asserted).</description>
      </entry>
      <entry value="16384" name="TDCR_FAULT_FOLLOWING_ERROR">
        <description>Latched. Armed or homing, an actuator's measured position stayed further than FOLLOW_ERR_MM from the speed-limited reference it follows for FOLLOW_ERR_MS: a wrong encoder direction (ACTn_ENC_REV) or a swapped encoder cable (the controller then drives away from the target), a jammed or overloaded actuator, a motor not powered, or a plan faster than the actuator. Outputs off. Remedy: check that the actuator moves when driven and that ACTn_ENC_REV matches its wiring (the encoder count must rise when the actuator extends); clear faults and home again.</description>
      </entry>
      <entry value="32768" name="TDCR_FAULT_ENCODER_DIRECTION">
        <description>Latched. An actuator was driven in one direction at a duty of at least ENC_DIR_DUTY for ENC_DIR_MS while its encoder moved the other way, or (except while seeking the end stop during homing) not at all: the encoder direction parameter ACTn_ENC_REV is wrong, the encoder's A/B wires or the motor wires are swapped, or the motor does not turn. Outputs off. Remedy: with the robot safe, drive the actuator briefly and check that the encoder count rises when it extends; fix ACTn_ENC_REV or the wiring; clear faults and home again.</description>
      </entry>
    </enum>
    <enum name="TDCR_SETPOINT_FLAGS" bitmask="true">
      <description>Flags of TDCR_CABLE_SETPOINT.</description>
      <entry value="1" name="TDCR_SETPOINT_FLAGS_VELOCITY_VALID">
        <description>The velocity field holds a feed-forward velocity to use; without it the controller ignores the velocity field and differentiates its interpolation.</description>
      </entry>
      <entry value="2" name="TDCR_SETPOINT_FLAGS_CLEAR_QUEUE">
        <description>Start of a new trajectory: drop every queued setpoint of this segment before queuing this one. The controller interpolates from its current setpoint to this one.</description>
      </entry>
    </enum>
    <enum name="TDCR_RESET_CAUSE">
      <description>Why the controller last started, as reported by the board.</description>
      <entry value="0" name="TDCR_RESET_CAUSE_UNKNOWN">
        <description>The board cannot tell (e.g. the sim port when started normally).</description>
      </entry>
      <entry value="1" name="TDCR_RESET_CAUSE_POWER_ON">
        <description>Power-on or brown-out reset.</description>
      </entry>
      <entry value="2" name="TDCR_RESET_CAUSE_SOFTWARE">
        <description>Software reset, e.g. MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN.</description>
      </entry>
      <entry value="3" name="TDCR_RESET_CAUSE_HW_WATCHDOG">
        <description>The hardware watchdog reset the controller (TDCR_FAULT_HW_WATCHDOG_RESET is set too).</description>
      </entry>
      <entry value="4" name="TDCR_RESET_CAUSE_PIN">
        <description>The reset pin or button.</description>
      </entry>
      <entry value="5" name="TDCR_RESET_CAUSE_FAULT">
        <description>A CPU fault reset the controller: the stack ran into its guard region (a stack overflow) or another HardFault. The fault handler cut the PWM outputs and the driver enable line before the reset. Remedy: report it with the firmware version (unless it was the test command MAV_CMD_TDCR_TEST_STACK_OVERFLOW).</description>
      </entry>
    </enum>
    <enum name="TDCR_HOME_METHOD">
      <description>How MAV_CMD_TDCR_HOME references the actuator positions.</description>
      <entry value="0" name="TDCR_HOME_METHOD_END_STOP">
        <description>Drive each actuator slowly to its retracted end stop until its encoder stalls, take that as the stroke's zero, then move back to the home cable lengths (parameters).</description>
      </entry>
      <entry value="1" name="TDCR_HOME_METHOD_CURRENT">
        <description>Declare the present position to be the home cable lengths (parameters) without moving: for a robot assembled straight at a known pose.</description>
      </entry>
    </enum>
    <enum name="TDCR_BUILD_FLAGS" bitmask="true">
      <description>How the firmware was built, reported in TDCR_SEGMENT_INFO.</description>
      <entry value="1" name="TDCR_BUILD_FLAGS_TEST_COMMANDS">
        <description>Built with TDCR_ENABLE_TEST_COMMANDS: test-only commands such as MAV_CMD_TDCR_TEST_HANG are accepted. Never on a robot in use.</description>
      </entry>
      <entry value="2" name="TDCR_BUILD_FLAGS_SIMULATED">
        <description>Simulated actuators (the sim port): no hardware moves.</description>
      </entry>
    </enum>
    <enum name="MAV_CMD">
      <description>Commands of the tdcr dialect, sent with COMMAND_LONG to a segment controller and always answered with COMMAND_ACK.</description>
      <entry value="31100" name="MAV_CMD_TDCR_HOME" hasLocation="false" isDestination="false">
        <description>Reference the actuator positions (homing). Accepted only in DISARMED (else MAV_RESULT_TEMPORARILY_REJECTED; a retry of the command that started the homing, confirmation above 0, is answered MAV_RESULT_IN_PROGRESS) and with a consistent configuration (else MAV_RESULT_DENIED with a STATUSTEXT); the host that starts it is the controller's commander until homing ends. The ACK (MAV_RESULT_ACCEPTED) means homing started; the state is HOMING while it runs and returns to DISARMED with TDCR_FAULT_NOT_HOMED cleared when done, or FAULT if it fails.</description>
        <param index="1" label="Segment" minValue="-1" maxValue="255" increment="1">Robot-wide segment index to home, or -1 for every segment of this controller.</param>
        <param index="2" label="Method" enum="TDCR_HOME_METHOD">Homing method.</param>
        <param index="3" reserved="true" default="0"/>
        <param index="4" reserved="true" default="0"/>
        <param index="5" reserved="true" default="0"/>
        <param index="6" reserved="true" default="0"/>
        <param index="7" reserved="true" default="0"/>
      </entry>
      <entry value="31101" name="MAV_CMD_TDCR_CLEAR_FAULTS" hasLocation="false" isDestination="false">
        <description>Clear latched faults and leave FAULT or ESTOP for DISARMED. Faults whose cause is still present stay set; the ACK is MAV_RESULT_ACCEPTED when every requested fault was cleared, MAV_RESULT_FAILED when some remain (see TDCR_CONTROLLER_STATUS.fault_flags). Never arms.</description>
        <param index="1" label="Mask" enum="TDCR_FAULT">Faults to clear (TDCR_FAULT bits, as a float holding an integer up to 2^24), 0 = all.</param>
        <param index="2" reserved="true" default="0"/>
        <param index="3" reserved="true" default="0"/>
        <param index="4" reserved="true" default="0"/>
        <param index="5" reserved="true" default="0"/>
        <param index="6" reserved="true" default="0"/>
        <param index="7" reserved="true" default="0"/>
      </entry>
      <entry value="31102" name="MAV_CMD_TDCR_ESTOP" hasLocation="false" isDestination="false">
        <description>Emergency stop: outputs off at once (before the ACK is sent), state ESTOP, setpoint queues emptied. Accepted in every state. Leave it with MAV_CMD_TDCR_CLEAR_FAULTS.</description>
        <param index="1" reserved="true" default="0"/>
        <param index="2" reserved="true" default="0"/>
        <param index="3" reserved="true" default="0"/>
        <param index="4" reserved="true" default="0"/>
        <param index="5" reserved="true" default="0"/>
        <param index="6" reserved="true" default="0"/>
        <param index="7" reserved="true" default="0"/>
      </entry>
      <entry value="31103" name="MAV_CMD_TDCR_RELEASE" hasLocation="false" isDestination="false">
        <description>Stop being this controller's commander while leaving it ARMED and holding, so that the next host to arm it (MAV_CMD_COMPONENT_ARM_DISARM param1 = 1, "claim") or to send it a setpoint drives it: what `tdcr arm` does before it exits. Only the commander may release (MAV_RESULT_DENIED for any other host, with a STATUSTEXT naming the commander); MAV_RESULT_TEMPORARILY_REJECTED unless ARMED. The hold still ends after ARM_IDLE_MS without setpoints.</description>
        <param index="1" reserved="true" default="0"/>
        <param index="2" reserved="true" default="0"/>
        <param index="3" reserved="true" default="0"/>
        <param index="4" reserved="true" default="0"/>
        <param index="5" reserved="true" default="0"/>
        <param index="6" reserved="true" default="0"/>
        <param index="7" reserved="true" default="0"/>
      </entry>
      <entry value="31190" name="MAV_CMD_TDCR_TEST_HANG" hasLocation="false" isDestination="false">
        <description>TEST ONLY: stop servicing the hardware watchdog and spin in the main loop, to prove that the watchdog resets a hung controller. Refused with MAV_RESULT_UNSUPPORTED unless the firmware was built with TDCR_ENABLE_TEST_COMMANDS (TDCR_BUILD_FLAGS_TEST_COMMANDS), and with MAV_RESULT_DENIED unless the state is DISARMED and param1 holds the magic value. After the reset TDCR_CONTROLLER_STATUS.reset_cause is TDCR_RESET_CAUSE_HW_WATCHDOG.</description>
        <param index="1" label="Magic" minValue="0" maxValue="65535" increment="1">Must be 4711, so that a stray command cannot hang a controller.</param>
        <param index="2" reserved="true" default="0"/>
        <param index="3" reserved="true" default="0"/>
        <param index="4" reserved="true" default="0"/>
        <param index="5" reserved="true" default="0"/>
        <param index="6" reserved="true" default="0"/>
        <param index="7" reserved="true" default="0"/>
      </entry>
      <entry value="31191" name="MAV_CMD_TDCR_TEST_STACK_OVERFLOW" hasLocation="false" isDestination="false">
        <description>TEST ONLY: overflow the stack on purpose (after the ACK has left), to prove that the stack guard cuts the outputs at once and resets the controller; after the reset TDCR_CONTROLLER_STATUS.reset_cause is TDCR_RESET_CAUSE_FAULT. Refused with MAV_RESULT_UNSUPPORTED unless the firmware was built with TDCR_ENABLE_TEST_COMMANDS on a board with a stack guard (stm32f4), with MAV_RESULT_DENIED unless param1 holds the magic value. Accepted while ARMED (from the commander), to show the outputs cut.</description>
        <param index="1" label="Magic" minValue="0" maxValue="65535" increment="1">Must be 4711, so that a stray command cannot reset a controller.</param>
        <param index="2" reserved="true" default="0"/>
        <param index="3" reserved="true" default="0"/>
        <param index="4" reserved="true" default="0"/>
        <param index="5" reserved="true" default="0"/>
        <param index="6" reserved="true" default="0"/>
        <param index="7" reserved="true" default="0"/>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="31100" name="TDCR_CABLE_SETPOINT">
      <description>Host to controller: the cable lengths one segment must have at a time on the controller's clock. The host streams them ahead of time (the lead time: for planned motions as much as the queue holds, TDCR_SEGMENT_INFO.queue_capacity, so a stalled host is absorbed; about 100 ms for jogging); the controller queues them per segment and interpolates linearly between them, so host jitter does not reach the actuators. Only accepted in ARMED. A rejected setpoint sets TDCR_FAULT_SETPOINT_INVALID and never moves the robot; a late one (more than SP_LATE_MAX_MS after its time) or one that finds the queue full is dropped and counted (TDCR_CONTROLLER_STATUS.setpoints_dropped), without a fault. There is no acknowledgement: TDCR_CABLE_STATE.setpoint_seq shows the last one used.</description>
      <field type="uint64_t" name="time_usec" units="us">Target time on the controller's clock (us since the controller booted; map host time with TIMESYNC).</field>
      <field type="uint32_t" name="seq">Sequence number, incremented by the host for every setpoint of this segment. Used to detect loss and to measure latency.</field>
      <field type="float[3]" name="length" units="m">Target cable lengths, one per tendon.</field>
      <field type="float[3]" name="velocity" units="m/s">Feed-forward cable velocities at time_usec, one per tendon; used only with TDCR_SETPOINT_FLAGS_VELOCITY_VALID, else send 0.</field>
      <field type="uint8_t" name="target_system">System id of the robot.</field>
      <field type="uint8_t" name="target_component">Component id of the controller driving the segment (MAV_COMP_ID_USER1 + controller index).</field>
      <field type="uint8_t" name="segment">Robot-wide segment index (0 = base).</field>
      <field type="uint8_t" name="flags" enum="TDCR_SETPOINT_FLAGS" display="bitmask">Setpoint flags.</field>
    </message>
    <message id="31101" name="TDCR_CABLE_STATE">
      <description>Controller to host, per segment: the measured and commanded state of the segment's cables. Sent at the telemetry rate (MAV_CMD_SET_MESSAGE_INTERVAL, default 20 Hz), all segments of a controller sampled at the same tick.</description>
      <field type="uint64_t" name="time_usec" units="us">Controller time of the sample (us since boot).</field>
      <field type="float[3]" name="length" units="m">Measured cable lengths (from the encoders).</field>
      <field type="float[3]" name="length_setpoint" units="m">Commanded cable lengths at this tick (the interpolated setpoint).</field>
      <field type="float[3]" name="velocity" units="m/s">Measured cable velocities.</field>
      <field type="int32_t[3]" name="encoder_count">Raw encoder counts of the segment's actuators (extended to 32 bits across hardware counter wrap-around).</field>
      <field type="uint32_t" name="fault_flags" enum="TDCR_FAULT" display="bitmask">Faults of the controller.</field>
      <field type="uint32_t" name="setpoint_seq">seq of the newest setpoint of this segment the controller accepted (0 before the first one).</field>
      <field type="int16_t[3]" name="pwm" units="c%">Signed PWM duty per actuator, -10000 to 10000 (0.01 %); positive drives toward a longer cable.</field>
      <field type="uint8_t" name="segment">Robot-wide segment index (0 = base).</field>
      <field type="uint8_t" name="state" enum="TDCR_CONTROLLER_STATE">State of the controller.</field>
      <field type="uint8_t" name="queue_depth">Setpoints of this segment queued for the future.</field>
    </message>
    <message id="31102" name="TDCR_SEGMENT_INFO">
      <description>Controller to host, per segment: identity and configuration, so the host can check that the controller matches the robot description and the dialect. Sent once per segment after boot and on MAV_CMD_REQUEST_MESSAGE (param1 = 31102, param2 = robot-wide segment index or -1 for all segments of the controller). The host refuses a controller whose dialect_hash differs from its own.</description>
      <field type="uint32_t[3]" name="uid">Unique hardware id of the controller board (e.g. the STM32 96-bit UID, words in address order; the sim port derives it from the controller index).</field>
      <field type="uint32_t" name="firmware_version">Firmware version: major in bits 31-24, minor 23-16, patch 15-8, bits 7-0 FIRMWARE_VERSION_TYPE (the AUTOPILOT_VERSION.flight_sw_version encoding).</field>
      <field type="uint32_t" name="dialect_hash">TDCR_DIALECT_HASH the firmware was built with (defined in docs/protocol.md).</field>
      <field type="float" name="length" units="m">Backbone length s of the segment.</field>
      <field type="float" name="tendon_radius" units="m">Distance d of the tendons from the backbone.</field>
      <field type="float[3]" name="tendon_angle" units="rad">Angles of the tendons about the segment's z axis, from x.</field>
      <field type="float[3]" name="length_min" units="m">Lower cable length limit per tendon (from the stroke limits).</field>
      <field type="float[3]" name="length_max" units="m">Upper cable length limit per tendon (from the stroke limits).</field>
      <field type="float" name="speed_max" units="m/s">Cable speed limit (the slowest actuator's).</field>
      <field type="uint8_t" name="segment">Robot-wide segment index (0 = base).</field>
      <field type="uint8_t" name="segment_count">Number of segments this controller drives (1 or 2).</field>
      <field type="uint8_t" name="actuator_count">Actuators of this controller (3 or 6).</field>
      <field type="uint8_t" name="sections">Spacer sections of the segment (straight tendon runs between disks); 0 = continuous backbone model.</field>
      <field type="uint8_t" name="build_flags" enum="TDCR_BUILD_FLAGS" display="bitmask">How the firmware was built.</field>
      <field type="char[16]" name="board">Board / PlatformIO environment the firmware was built for (e.g. "sim", "stm32f4"), NUL-padded; the host names it when asking to reflash.</field>
      <extensions/>
      <field type="uint8_t" name="queue_capacity">Setpoints the controller can queue per segment (TDCR_CABLE_SETPOINT); the host keeps fewer than this ahead. 0: unknown (an older firmware).</field>
      <field type="uint16_t" name="lead_max" units="ms">Setpoints due further ahead than this are rejected (parameter SP_LEAD_MAX_MS).</field>
    </message>
    <message id="31103" name="TDCR_CONTROLLER_STATUS">
      <description>Controller to host, once per controller: health of the control loop and the setpoint stream. Sent at 1 Hz by default (MAV_CMD_SET_MESSAGE_INTERVAL).</description>
      <field type="uint64_t" name="time_usec" units="us">Controller time (us since boot).</field>
      <field type="uint32_t" name="tick">Control ticks since boot.</field>
      <field type="uint32_t" name="fault_flags" enum="TDCR_FAULT" display="bitmask">Faults of the controller.</field>
      <field type="uint32_t" name="loop_time_max" units="us">Worst-case control tick duration since boot.</field>
      <field type="uint32_t" name="setpoints_accepted">Setpoints accepted since boot (all segments).</field>
      <field type="uint32_t" name="setpoints_rejected">Setpoints rejected since boot (all segments), see TDCR_FAULT_SETPOINT_INVALID.</field>
      <field type="uint32_t" name="setpoints_dropped">Setpoints dropped since boot (all segments) for their timing: more than SP_LATE_MAX_MS late, or the segment's queue full. Not a fault: the robot went on with its queued plan.</field>
      <field type="uint16_t" name="loop_period" units="us">Nominal control period (1000 us at the default 1 kHz).</field>
      <field type="uint16_t" name="loop_time_avg" units="us">Mean control tick duration over the last second.</field>
      <field type="uint8_t" name="state" enum="TDCR_CONTROLLER_STATE">State of the controller.</field>
      <field type="uint8_t" name="reset_cause" enum="TDCR_RESET_CAUSE">Why the controller last started.</field>
      <field type="uint32_t" name="rx_crc_errors">Received frames dropped for a bad CRC (or CRC_EXTRA: a message id this firmware does not know) since boot.</field>
      <field type="uint32_t" name="rx_parser_drops">Frame candidates the receiver dropped for another reason since boot: a bad header, or a frame cut short (a complete frame found inside it).</field>
      <field type="uint32_t" name="rx_overruns">Received bytes lost before the firmware could parse them since boot (serial overrun or framing error, receive buffer full).</field>
      <field type="uint32_t" name="can_errors">CAN frames lost since boot (reassembly drops, receive FIFO overruns, bus-off events); 0 on a serial link.</field>
      <field type="uint32_t" name="events_dropped">STATUSTEXT messages dropped because the controller's message queue was full, since boot.</field>
      <field type="uint32_t" name="tx_dropped">Telemetry frames not sent because the transmit buffer was full, since boot (replies are never dropped).</field>
      <field type="uint8_t" name="commander_system">System id of the host that drives this controller (armed it or started homing), 0 when none: only that host's arm, setpoint, homing and parameter commands are accepted until the controller leaves ARMED or HOMING.</field>
      <field type="uint8_t" name="commander_component">Component id of that host, 0 when none.</field>
      <field type="uint32_t" name="tick_late_max" units="us">Latest start of a control tick after its due time (the timer event), since boot. Above LOOP_OVR_US (default: the control period) it is a TDCR_FAULT_LOOP_OVERRUN.</field>
      <field type="uint16_t" name="tick_late_p99" units="us">99th percentile of the control ticks' start lateness over the last full second.</field>
      <field type="uint32_t" name="ticks_missed">Control periods in which no tick ran, since boot (the tick was held off for a whole period or more).</field>
      <extensions/>
      <field type="uint8_t" name="signing">1 when the controller has a MAVLink 2 signing key (installed with SETUP_SIGNING, docs/signing.md): it then acts only on correctly signed messages for everything that changes its state (an e-stop excepted) and signs its own; 0 without a key.</field>
      <field type="uint32_t" name="rx_unsigned_refused">Unsigned messages addressed to this controller refused since boot because it has a signing key and they would change its state (setpoints, commands other than the e-stop, PARAM_SET, SETUP_SIGNING).</field>
      <field type="uint32_t" name="rx_signature_refused">Signed messages addressed to this controller refused since boot: a signature not made with its key, a replayed timestamp (not above its stream's last), or a new stream more than a minute behind the newest timestamp.</field>
    </message>
  </messages>
</mavlink>
