<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS profile for fast, reliable discovery on one machine. Loaded through
     FASTRTPS_DEFAULT_PROFILES_FILE by capacity_ws/setup.bash. Measured (see ../README.md):
     default discovery is bimodal (0.3 s or ~3 s); 10 initial announcements every 100 ms and a
     0.5 s lease announcement give 0.2-0.3 s every time. Discovery stays on loopback because the
     environment also sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST. -->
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
</profiles>
