# sepassured daemon configuration. Install as /etc/sepassured/sepassured.yaml;
# check it with:  sepassured check-config /etc/sepassured/sepassured.yaml
#
# Every value below is the built-in default: a key you leave out takes the value shown
# here, and an empty file runs the daemon with all of them. Unknown keys are an error.
#
# Units: lengths and speeds carry their unit in the value, e.g. "4000 ft", "1.2 km",
#   "29 kt" (lengths: m, km, ft, nmi; speeds: m/s, km/h, kt). A bare number is refused
#   there, so feet are never taken for metres. Times and angles are plain numbers in
#   keys that name their unit (..._s: seconds, ..._deg: degrees).
# Altitudes are above mean sea level (AMSL), as in GLOBAL_POSITION_INT and in missions
#   sepassured uploads.

mavlink:
  # Telemetry link: where the daemon hears ADSB_VEHICLE, GLOBAL_POSITION_INT and
  # HEARTBEAT and sends STATUSTEXT / COLLISION. pymavlink-style (MAVSDK-style too):
  #   udpin:HOST:PORT    listen on HOST:PORT (mavlink-router sends here); HOST is an
  #                      IPv4 address: 127.0.0.1 (this machine only; an empty HOST means
  #                      it too) or, written out, 0.0.0.0 for every interface
  #   udpout:HOST:PORT   send to HOST:PORT and hear the replies
  #   tcp:HOST:PORT      connect to a TCP server (SITL's 5760, mavlink-router's TCP port)
  #   tcpin:HOST:PORT    be a TCP server
  #   /dev/DEVICE:BAUD   a serial port (also /dev/DEVICE,BAUD; BAUD defaults to 57600),
  #                      e.g. /dev/serial0:921600; then MAVSDK cannot have the same
  #                      port: use mavlink-router.
  url: udpin:127.0.0.1:14551
  # MAVLink system id the daemon sends as: the autopilot's own (SYSID_THISMAV on
  # ArduPilot, MAV_SYS_ID on PX4), since components of one vehicle share it. 1..255.
  system_id: 1
  # MAVLink component id the daemon sends as: 191 is MAV_COMP_ID_ONBOARD_COMPUTER.
  # Keep it different from mavsdk.component_id. 1..255.
  component_id: 191
  # MAVLink 2 signing key: an absolute path to a file holding 32 raw bytes or 64 hex
  # digits (for a passphrase, its SHA-256: printf %s PASS | sha256sum | cut -c1-64).
  # Make it readable by the sepassured user only. null: the link is not signed.
  signing_key_file: null
  # System id of the autopilot whose position, heartbeat and mission count (1..255).
  # With null, the first system whose HEARTBEAT comes from an autopilot component.
  autopilot_system_id: null
  # Seconds without the autopilot's HEARTBEAT (sent at 1 Hz) after which the link
  # counts as lost and the daemon stops acting until it is back. > 0.
  heartbeat_timeout_s: 3.0

mavsdk:
  # Mission link: MAVSDK downloads the operator's mission and uploads avoidance
  # missions through it. The forms of mavlink.url, or MAVSDK's own (udpin://IP:PORT,
  # udpout://HOST:PORT, tcpin://IP:PORT, tcpout://HOST:PORT, serial:///dev/DEVICE:BAUD).
  # Give it its own mavlink-router endpoint, and let it listen on loopback: MAVSDK binds
  # the local end of a udpout:// link on every interface.
  url: udpin://127.0.0.1:14552
  # Autopilot flavour, for its mission conventions (ArduPilot keeps home at seq 0):
  # auto (read from its HEARTBEAT), ardupilot or px4.
  autopilot: auto
  # MAVLink system id MAVSDK sends as (MAVSDK's companion-computer preset: 1). 1..255.
  system_id: 1
  # MAVLink component id MAVSDK sends as (preset: 195, MAV_COMP_ID_PATHPLANNER). 1..255.
  component_id: 195
  # Seconds to wait for the autopilot's first HEARTBEAT on this link. > 0.
  connect_timeout_s: 10.0
  # Timeout of each remote call (mission download, upload), seconds. > 0.
  call_timeout_s: 15.0
  # Seconds to wait for MISSION_CURRENT to confirm the new current item. > 0.
  verify_timeout_s: 3.0
  # Further attempts after a timeout or a transient failure (a refusal is not
  # retried; the autopilot's previous mission stays in place). 0..20.
  retries: 2
  # Seconds before the first retry, doubled for each further one. 0..60.
  retry_backoff_s: 0.5

separation:
  # Separation minima the planned path keeps from every intruder (horizontal OR
  # vertical). A preset:
  #   paper      4000 ft / 500 ft  (Duffield, Ning & McLain 2016)
  #   do365-dwc  4000 ft / 450 ft  (RTCA DO-365 detect-and-avoid well clear)
  #   f3442      2000 ft / 250 ft  (ASTM F3442 small-UAS well clear)
  # or custom, with both values below given (and then only with preset custom).
  preset: do365-dwc
  # horizontal: 4000 ft   # custom horizontal minimum (a length > 0)
  # vertical: 450 ft      # custom vertical minimum (a length > 0)

planner:
  # Path nodes, start and end included (the paper: 78 intermediate + 2). 3..1000.
  nodes: 80
  # Largest flight-path angle up, degrees (0 < angle < 90).
  max_climb_deg: 8.0
  # Largest flight-path angle down, degrees (0 < angle < 90).
  max_descent_deg: 8.0
  # Largest angle a leg may make with the mission leg, degrees (0 < angle < 90).
  max_lateral_deg: 45.0
  # Altitude floor: no point of an avoidance path goes below it (AMSL length, e.g.
  # "150 m"). null: no floor. Mind the terrain: this is not above ground.
  floor_msl: null
  # Altitude ceiling (AMSL length, e.g. "400 ft" above a sea-level site). null: none.
  ceiling_msl: null
  # How far left or right of the mission leg an avoidance path may go (a length > 0,
  # e.g. "1 nmi"). null: unbounded.
  corridor_half_width: null
  # Pieces each conflicting leg is cut into in a horizontal avoidance run. 1..100.
  horizontal_subintervals: 4
  # How much faster than the nominal speed a leg may be flown, as a fraction (0..1):
  # node times follow the straight line, so a leg that bends is flown faster.
  speed_tolerance: 0.1
  # k of the k-sigma buffer around each intruder: its volume grows by
  # k * (position sigma + velocity sigma * look-ahead time); tracks without a valid
  # velocity get a large velocity sigma, so this is what keeps them conservative.
  # 2 covers ~95 % of ADS-B error per axis; 0 plans against the bare minima. 0..10.
  sigma_k: 2.0
  # The buffers grow with look-ahead only up to this many seconds: later errors are
  # caught by later replans while there is time to turn away. >= 0.
  sigma_horizon_s: 30.0
  # Replanning: a candidate passing an intruder on the other side than the plan being
  # flown counts this much longer, so noise cannot flip a climb into a descent. >= 0.
  switch_penalty: 500 m
  # Also try every split of the intruders (left/right, above/below) beyond the
  # paper's nine heuristics: more candidates, more solve time. true or false.
  extended: false
  # 3-D candidates, each intruder passed on its own axis (over or under one, around
  # another) with both x and z free:
  #   fallback  only when no single-axis path is safe (the paper's plans unchanged)
  #   always    also when one is: they compete on length
  #   off       never
  three_d: fallback
  # Wider volumes to plan against first, as factors of the minima (e.g. [1.2]); the
  # minima themselves only when none of them has a safe path. Each in (1, 3].
  margins: []
  # When no path at the mission's speed is safe, try every candidate again at these
  # multiples of it (an earlier or later arrival; each leg's speed is commanded). Keep
  # them inside the airframe's airspeed range. Each 0.2..5; [] for the mission's speed.
  speed_factors: [0.8, 1.2]

guardian:
  # Seconds between replans (ADS-B reports come at ~1 Hz; the paper used 10 s).
  # 0.05..600.
  replan_period_s: 1.0
  # Look-ahead horizon along the operator's mission: conflicts are looked for this far
  # ahead, and the avoidance path ends here (or at the end of the current leg). Long
  # range is the point: a short horizon leaves a slow aircraft no room. A length > 0.
  horizon: 10 nmi
  # Compute + upload latency allowance, seconds: planning starts from where the
  # aircraft will be this much later, when the new mission can take effect. 0..60.
  latency_allowance_s: 3.0
  # Upload rate limit: at least this many seconds between two mission uploads
  # (an identical mission is never uploaded twice anyway). 0..3600.
  min_upload_interval_s: 5.0
  # What to do when no avoidance path is feasible (after keeping whichever mission
  # stays safe longest, and alerting the ground station):
  #   none    nothing more: the remote pilot stays in command
  #   loiter  command LOITER (ArduPilot) / HOLD (PX4) where the aircraft is
  #   rtl     command return to launch
  fallback: none
  # When the daemon may upload missions:
  #   armed-in-mission  only when armed and in the mission mode (AUTO / MISSION)
  #   always            whenever the autopilot answers (bench tests, SITL)
  #   never             advisory mode: alerts and logs only, no uploads
  act_when: armed-in-mission
  # Least seconds between two STATUSTEXT messages to the ground station. 0..600.
  statustext_min_interval_s: 2.0
  # No avoidance waypoint goes below home + this height, whatever planner.floor_msl
  # says (but never above the operator's own altitude on the leg). A length >= 0.
  floor_agl: 30 m
  # Optionally, no avoidance waypoint above home + this height. null: none.
  ceiling_agl: null

airframe:
  # What the guardian assumes of the aircraft when the autopilot's parameters cannot be
  # read (ArduPlane AIRSPEED_CRUISE/MIN/MAX, TECS_CLMB_MAX/TECS_SINK_MAX; PX4
  # FW_AIRSPD_TRIM/MIN/MAX, FW_T_CLMB_R_SP/FW_T_SINK_R_SP). Speeds > 0.
  # The autopilot's default cruise airspeed (restored after every avoidance).
  cruise_airspeed: 15 m/s
  # Never commanded below this airspeed (a margin above the stall).
  min_airspeed: 10 m/s
  # Never commanded above this airspeed.
  max_airspeed: 25 m/s
  # The autopilot's climb rate limit in its mission mode.
  max_climb_rate: 5 m/s
  # The autopilot's sink rate limit in its mission mode.
  max_sink_rate: 5 m/s
  # Waypoint acceptance radius (ArduPlane WP_RADIUS, PX4 NAV_ACC_RAD): avoidance
  # waypoints are kept at least twice this far apart where that is no less safe.
  waypoint_radius: 50 m
  # Read them from the autopilot at start (the values above fill what it lacks).
  read_parameters: true

traffic:
  # ICAO addresses of the ownship's own ADS-B out, 6 hex digits in quotes, e.g.
  # ["A1B2C3"]: reports from them are not traffic. [] for none.
  own_icao: []
  # Callsigns that are the ownship too (1-8 letters or digits), e.g. ["N123AB"].
  own_callsigns: []
  # Seconds without a report after which a track is dropped (ArduPilot's AP_ADSB
  # uses 5 s). > 0.
  track_timeout_s: 5.0
  # Range gate: traffic farther away horizontally is ignored (a length > 0, or null
  # for no gate).
  max_range: 20 nmi
  # Relative-altitude gate: traffic farther above or below the ownship is ignored
  # (a length > 0, or null for no gate). 5000 ft is 10x the largest vertical minimum;
  # a 2000 ft/min descent needs 2.5 min to close it.
  max_relative_altitude: 5000 ft
  # Most tracks kept at once; when full, a newcomer gets in only by being more
  # threatening than the least threatening track, which gives way. >= 1.
  max_tracks: 64
  # Plausibility: a report implying a faster ground speed is corrupt and dropped
  # (a speed > 0).
  max_speed: 600 kt
  # Plausibility: a faster climb or descent is implausible (a vertical speed > 0,
  # in ft/min or m/s).
  max_vertical_speed: 10000 ft/min
  # Slack on top of max_speed x elapsed time: a report farther from a track cannot be
  # its aircraft and starts another track of its address (a length >= 0).
  position_jump_margin: 300 m
  # Vertical slack on top of max_vertical_speed x elapsed time (a length >= 0).
  vertical_jump_margin: 100 m
  # Keep surface vehicles (EMERGENCY_SURFACE / SERVICE_SURFACE emitters). true/false.
  accept_surface_emitters: false
  # Keep POINT_OBSTACLE reports (fixed obstacles are not traffic). true/false.
  accept_obstacles: false
  # Keep reports flagged SIMULATED (simulators, sepassured inject). true/false.
  accept_simulated: true
  # Added to barometric (pressure-altitude) ADS-B reports to make them geometric
  # (GNSS, like the ownship's): about +27 ft per hPa the QNH is above 1013.25; it can
  # exceed 500 ft in cold or stormy weather. A length, may be negative.
  baro_to_geometric_offset: 0 m
  # Remaining 1-sigma doubt of a pressure altitude after the offset (a length >= 0).
  baro_sigma: 30 m
  # 1-sigma horizontal position error of a report (NACp 8: 95 % within 93 m) (>= 0).
  position_sigma_h: 50 m
  # 1-sigma vertical position error of a report (a length >= 0).
  position_sigma_v: 15 m
  # 1-sigma horizontal velocity error of a report (NACv 2: 95 % within 3 m/s) (>= 0).
  velocity_sigma_h: 1.5 m/s
  # 1-sigma vertical rate error of a report (a vertical speed >= 0).
  velocity_sigma_v: 1.0 m/s
  # Speed assumed for a track reporting no velocity (250 kt: the US limit below
  # 10,000 ft); it grows the track's position doubt with time. A speed > 0.
  unknown_speed: 250 kt
  # Vertical rate assumed when none is reported (a vertical speed > 0).
  unknown_vertical_speed: 2000 ft/min
  # Time constant (s) of the smoothing of each track's reported velocity: a report
  # moves the estimate by dt / this of its difference; 0 uses each report as is. 0..600.
  velocity_smoothing_s: 10.0
  # A smoothed vertical rate below this counts as level flight (ADS-B rates come in
  # 64 ft/min steps with noise of that order). A vertical speed >= 0.
  level_deadband: 100 ft/min
  # Seconds ahead the track table looks when ranking tracks by threat. > 0.
  threat_horizon_s: 120.0
  # At most this many of the most threatening tracks go to the planner. >= 1.
  max_planner_intruders: 32
  # How a measurably turning track is predicted: straight (at its velocity), arc (on
  # its turn) or envelope (straight, on its turn and on a turn two sigmas tighter; each
  # is avoided when a path can clear them all).
  turn_prediction: envelope
  # A climbing or descending track may level off at any moment: avoid its level-offs
  # near our altitude too (true/false). Off: against a track descending towards us they
  # leave only a horizontal escape, which a slow or thrust-limited aircraft may not fly
  # as planned (sitl/RESULTS.md).
  level_off_prediction: false
  # A climbing or descending track may change its rate by this much at any moment: the
  # rates plus and minus this bound every such change and are avoided too (0: the
  # reported rate only). A vertical speed >= 0.
  vertical_rate_change: 0 ft/min
  # Seconds ahead the turn, level-off and rate-change hypotheses reach. 0..3600.
  prediction_horizon_s: 300.0
  # Tracks one ICAO address may hold at once: reports of it from two places (a spoofer,
  # or two aircraft sharing it) keep one track for each, and both are avoided. >= 1.
  max_hypotheses: 4

ownship:
  # Seconds after which the autopilot's GLOBAL_POSITION_INT is stale (it streams
  # at 2-50 Hz). > 0.
  position_timeout_s: 2.0
  # Seconds after which GPS_RAW_INT no longer vouches for a fix. > 0.
  fix_timeout_s: 5.0
  # Weakest GNSS fix accepted (GPS_FIX_TYPE): 3 = 3D fix, 4 = DGPS, 5 = RTK float,
  # 6 = RTK fixed. 2..8.
  min_fix_type: 3

service:
  # State directory: the operator's saved mission lives here, so a restart keeps it.
  # systemd's StateDirectory=sepassured creates it. An absolute path.
  state_dir: /var/lib/sepassured
  # Log line format on stdout (journald): text, or json (one JSON object a line).
  log_format: text
  # Log level: debug, info (one line per replan), warning or error.
  log_level: info
  # On SIGTERM / SIGINT, upload the operator's mission back before exiting
  # (true), or leave the autopilot's current mission as it is (false).
  restore_mission_on_shutdown: true
