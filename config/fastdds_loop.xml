<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile the mrac_altitude nodes load when the user has set none
  (mrac_altitude/ros/middleware.py).  ROS QoS (history, depth, reliability,
  durability) still comes from the code: RMW_FASTRTPS_USE_QOS_FROM_XML stays unset.

  Writers: a heartbeat every 250 ms instead of Fast DDS 2.14's 3 s.  A sample
  dropped under load (a full shared-memory port or socket buffer) is repaired
  only after the next heartbeat, and the reader holds every later sample of that
  writer back until then: with 3 s, one topic of a recorder fell seconds behind
  the others and a recorder killed meanwhile lost them.  Not faster: every
  heartbeat also goes to readers that died, and Fast DDS 2.14's shared-memory
  transport can hang a writer that keeps sending to a dead process's port
  (eProsima/Fast-DDS#6485); at 50 ms that hung a lockstep plant after a
  recorder was SIGKILLed.

  UDPv4 only (no shared memory) where rmw_fastrtps lets the profile choose the
  transports; with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST it sets its own
  (loopback UDP and shared memory).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="mrac_altitude_participant" is_default_profile="true">
    <rtps>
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
