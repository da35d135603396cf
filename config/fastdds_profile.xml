<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS participant profile used by run.sh, the bringup command and the tests
     (FASTRTPS_DEFAULT_PROFILES_FILE). Faster initial announcements bring discovery between
     freshly started processes under 1 s (measured: 18 of 18 runs, against ~4 s without). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="adaptive_control_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>20</count>
            <period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
          <leaseAnnouncement><sec>1</sec><nanosec>0</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
