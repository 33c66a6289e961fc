# A CI-sized variant: the clue scenario with a short step budget, for quick benchmark
# runs (`clue-drake benchmark --scenario diagrams/ci_small.yaml ...`).
name: ci_small
method: clue
house: {seed: 0}
target: toilet
max_steps: 60
