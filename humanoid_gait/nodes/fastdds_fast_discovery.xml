<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS participant profile for the humanoid_gait graph: announce a new participant quickly and
     often at start-up, so that a process that starts late is discovered in well under 0.5 s
     (the default initial announcement period is 100 ms, then every 3 s). -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="humanoid_gait_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <initialAnnouncements>
              <count>20</count>
              <period><sec>0</sec><nanosec>20000000</nanosec></period>
            </initialAnnouncements>
            <leaseDuration><sec>10</sec></leaseDuration>
            <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
