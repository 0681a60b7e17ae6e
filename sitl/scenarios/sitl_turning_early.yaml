# sitl_turning.yaml with time to spare for PX4's SIH plane: there, measured ~12 s into
# its turn, the intruder left the 13.7 m/s plane 50 s before it crossed, too little for
# its 3 m/s climb at full throttle (10 uploads and a loss of well clear whatever the turn
# prediction). Here it flies south at 40 m/s 4.5 km to the left of the leg, turns left at
# the standard rate 30 s after injection for 30 s, rolls out heading east 3.7 km left of
# the leg and crosses it about 153 s after injection, where a 13.7 m/s aircraft is then:
# some 110 s after the turn can be measured. No `origin`: see sitl_head_on.yaml.
name: sitl-turning-early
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
  - id: turning
    position: [-4500, 4066, 100]
    velocity: [0, -40, 0]
    manoeuvres:
      - {start: 30, duration: 30, turn_rate: -3}
