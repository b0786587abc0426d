<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant defaults of the tv graph (FASTRTPS_DEFAULT_PROFILES_FILE; set by
  scripts/env.sh and by tv launch unless the user set it).

  Why: a participant announces itself 5 times in its first 0.5 s, then every 3 s, and it does
  not answer a newcomer's announcement. Nodes of one graph start up to ~2 s apart (imports, numba
  caches), so a node that comes up late was discovered only at the next 3 s announcement of
  the earlier ones: measured 2.8-3.7 s from creation to matched, against 0.1-0.5 s with these
  settings (100 announcements 50 ms apart, then one a second). The cost is one small UDP
  datagram per participant per 50 ms during its first 5 s.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="tv_default_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <initialAnnouncements>
              <count>100</count>
              <period><sec>0</sec><nanosec>50000000</nanosec></period>
            </initialAnnouncements>
            <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
