<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile the mrac_altitude nodes load when the user has set none
  (mrac_altitude/ros/middleware.py).  One change from Fast DDS 2.14's defaults:
  reliable writers send a heartbeat every 50 ms instead of every 3 s.  A sample
  dropped under load (a full shared-memory port or socket buffer) is then
  repaired within about 0.1 s; with 3 s, the reader holds every later sample of
  that writer back until the repair, and a recorder killed meanwhile loses up
  to 3 s of that topic.  ROS QoS (history, depth, reliability, durability)
  still comes from the code: RMW_FASTRTPS_USE_QOS_FROM_XML stays unset.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <publisher profile_name="mrac_altitude_loop_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
    <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
  </publisher>
</profiles>
