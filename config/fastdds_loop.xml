<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile the mrac_altitude nodes load when the user has set none
  (mrac_altitude/ros/middleware.py).  ROS QoS (history, depth, reliability,
  durability) still comes from the code: RMW_FASTRTPS_USE_QOS_FROM_XML stays unset.

  User data over UDPv4 only, never Fast DDS 2.14's shared-memory transport.  A
  writer that sends to the port of a process that died (SIGKILL, OOM, crash)
  can block in publish() for ever: under gdb, a lockstep plant that had sent
  to a SIGKILLed recorder was stuck in SharedMemManager::Port::regenerate_port
  (eProsima/Fast-DDS#6485; the port's mutex is a non-robust boost
  interprocess_mutex).  A lockstep flight whose recorders were SIGKILLed then
  stalled for 400 s in CI (2026-12-14) with the plant silent, as that hang
  leaves it; a plain kill-the-reader loop did not reproduce it in 60 kills.
  Two settings, because rmw_fastrtps
  chooses the transports itself when ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
  (shared memory and UDP) and from builtinTransports otherwise:
  * defaultUnicastLocatorList: every participant of the package asks for user
    data on UDPv4 (any interface, default port) and opens no shared-memory port,
    whatever the transports; discovery already uses UDP (metatraffic);
  * builtinTransports UDPv4 where the profile chooses the transports.
  Loopback UDP costs little at 250 Hz; nodes composed in one process (the
  `loop` executable) talk in-process and use no transport at all.

  Writers: a heartbeat every 250 ms instead of Fast DDS 2.14's 3 s.  A sample
  dropped under load (a full socket buffer) is repaired only after the next
  heartbeat, and the reader holds every later sample of that writer back until
  then: with 3 s, one topic of a recorder fell seconds behind the others and a
  recorder killed meanwhile lost them.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="mrac_altitude_participant" is_default_profile="true">
    <rtps>
      <defaultUnicastLocatorList>
        <locator>
          <udpv4/>
        </locator>
      </defaultUnicastLocatorList>
      <builtinTransports>UDPv4</builtinTransports>
    </rtps>
  </participant>
  <publisher profile_name="mrac_altitude_loop_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>250000000</nanosec>
      </heartbeatPeriod>
    </times>
    <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
  </publisher>
</profiles>
