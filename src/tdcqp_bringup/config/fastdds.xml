<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS participant profile for tdcqp's graph (FASTRTPS_DEFAULT_PROFILES_FILE; tools/env.sh
     sets it unless already set).  Why: with Fast DDS's defaults (5 initial announcements, then
     one every 3 s) a node that misses the first ones is matched only at the next periodic
     announcement; measured here, the run monitor matched the graph 3.5-3.9 s after launch.
     20 announcements at 100 ms and a 0.5 s period: 1.2-1.4 s.
     Writers: a heartbeat every 50 ms (Fast DDS's default: 3 s).  A reliable sample that a
     loaded reader missed is repaired after the writer's next heartbeat; in lockstep nothing
     else moves until it is, so with 3 s a lost sample stalled the graph for seconds and the
     writer's history overwrote what a slow recorder had not taken yet (measured, S4 with both
     cores busy: sim_node re-sent 13 ticks, the monitor lost 700 of 8000 commands).  No QoS
     of any topic changes. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="tdcqp_fast_discovery" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>10</sec></leaseDuration>
          <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
          <initialAnnouncements>
            <count>20</count>
            <period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="tdcqp_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
