<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS profiles for fast, reliable discovery and acknowledgement on one machine. Loaded through
     FASTRTPS_DEFAULT_PROFILES_FILE by capacity_ws/setup.bash. Measured (see ../README.md):
     default discovery is bimodal (0.3 s or ~3 s); 10 initial announcements every 100 ms and a
     0.5 s lease announcement give 0.2-0.3 s every time. Discovery stays on loopback because the
     environment also sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.
     Writers: a reliable writer learns that its readers have a sample when they answer its heartbeat, every 3 s by
     default, so a wait for acknowledgement (the simulation's first joint states before its first /clock, the last
     samples before a node exits) took up to 3 s: the experiment's brake release came 2.9-3.0 s after its start,
     each run_experiment took 16.6 s. With a 200 ms heartbeat: 0.1-0.2 s and 10.7 s, the real-time factor the same
     (7.05-7.51x against 6.18-7.23x). ROS QoS (history, depth, reliability, durability) still comes from the nodes. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="capacity_fast_discovery" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>10</count>
            <period>
              <sec>0</sec>
              <nanosec>100000000</nanosec>
            </period>
          </initialAnnouncements>
          <leaseAnnouncement>
            <sec>0</sec>
            <nanosec>500000000</nanosec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="capacity_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>200000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
