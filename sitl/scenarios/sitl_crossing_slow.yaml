# sitl_crossing.yaml sized for PX4's SIH airplane, which flies 13.7 m/s (full throttle,
# below its 15 m/s FW_AIRSPD_TRIM) instead of the 22 m/s of ArduPlane SITL: against
# sitl_crossing.yaml it is 1.2 km short of the crossing point when the intruder crosses,
# and nothing conflicts. Here the intruder, 3 km to the right at the aircraft's altitude
# flying right-to-left at 20 m/s, crosses the leg 2.05 km down it about 150 s after
# injection, where a 13.7 m/s aircraft is at that moment; the second, 300 m above on a
# parallel track, should cause no manoeuvre. No `origin`: see sitl_head_on.yaml.
name: sitl-crossing-slow
units: {length: m, speed: m/s, vertical_speed: m/s, time: s}
separation: {horizontal: 610, vertical: 76}   # ASTM F3442 well clear (2000 ft / 250 ft)
ownship:
  start: [0, 0, 100]
  end: [0, 6000, 100]
  speed: 14
planner:
  nodes: 40
  replan_period: 1
adsb:
  rate: 1
  nacp: 8
  nacv: 1
intruders:
  - {id: crossing, position: [3000, 2050, 100], velocity: [-20, 0, 0]}
  - {id: high-left, position: [-2000, -1000, 400], velocity: [0, 16, 0]}
