# The noise sweep of issue 18 on the rerun at 8c42a68: the default simulated perception
# with every error scaled by 2 (scale 1 is `main`; docs/perception.md says what the scale
# multiplies). The same settings as benchmarks/hm3d_600/noise_2.yaml.
perception:
  noise_scale: 2
