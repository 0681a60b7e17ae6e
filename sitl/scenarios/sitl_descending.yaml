# A descending intruder for a SITL fixed-wing; no `origin` (inject it with
# --origin-from-ownship, see sitl_head_on.yaml, or let `sepassured sitl-eval` place it at
# the live aircraft). One intruder 6 km ahead and 280 m above, flying straight at the
# aircraft at 28 m/s while descending at 2.2 m/s: against PX4's SIH plane (~17 m/s)
# closing at about 45 m/s, the closest approach comes about 133 s after injection, with
# the intruder by then some 13 m below the aircraft. The vertical gap closes through the
# whole encounter, so a climb over the intruder is the wrong answer and a descent under
# it meets the floor (30 m above home, the aircraft at 120 m): a test of the vertical
# prediction of a moving intruder and of the floor.
name: sitl-descending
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
  - {id: descending, position: [0, 6000, 380], velocity: [0, -28, -2.2]}
