# The main job: one CLUE episode in a generated house, simulated perception, CPU only.
# Every key not given here keeps its default (see clue_drake/sim/scenario.py); the
# `method` preset sets fusion, exploration and verification first.
name: clue_toilet
method: clue
house: {seed: 0}
target: toilet
seed: 0
schedule: {period: 0.4}
max_steps: 500
perception:
  backend: simulated
