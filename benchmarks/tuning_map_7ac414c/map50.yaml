# The robot's map 50 m square around the start (VLFM's ObstacleMap: 1000 px at 20 px/m)
# instead of the default 30 m.
mapping:
  size_m: 50
