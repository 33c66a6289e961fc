# The noise sweep on the rerun at e772a38: the default simulated perception with every
# error scaled by 2 (scale 1 is `main`; docs/perception.md says what the scale
# multiplies). The same settings as benchmarks/hm3d_600_0fbf719/noise_2.yaml.
perception:
  noise_scale: 2
