# sitl_turning.yaml sized for ArduPlane SITL (22 m/s, 23.5 over the ground): the same
# turn, 1.23 km further down the leg. The intruder flies south at 40 m/s 3 km to the left
# of the leg, at the aircraft's altitude: straight on it passes 3 km abeam, clear of the
# 610 m well-clear radius. 40 s after injection it turns left at the standard rate
# (3 deg/s) for 30 s, rolls out heading east and crosses the leg 2.36 km south of where it
# turned, about 126 s after injection, where a 23.5 m/s aircraft is then (sim: 25.6 s of
# loss without avoidance). No `origin`: see sitl_head_on.yaml.
name: sitl-turning-fast
units: {length: m, speed: m/s, vertical_speed: m/s, time: s}
separation: {horizontal: 610, vertical: 76}   # ASTM F3442 well clear (2000 ft / 250 ft)
ownship:
  start: [0, 0, 100]
  end: [0, 6000, 100]
  speed: 22
planner:
  nodes: 40
  replan_period: 1
adsb:
  rate: 1
  nacp: 8
  nacv: 1
intruders:
  - id: turning
    position: [-3000, 5320, 100]
    velocity: [0, -40, 0]
    manoeuvres:
      - {start: 40, duration: 30, turn_rate: -3}
