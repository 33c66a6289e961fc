# The noise sweep of issue 18 on the rerun at 8c42a68: the default simulated perception
# with every error scaled by 0 (scale 1 is `main`; docs/perception.md says what the scale
# multiplies). The same settings as benchmarks/hm3d_600/noise_0.yaml.
perception:
  noise_scale: 0
