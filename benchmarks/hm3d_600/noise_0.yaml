# The noise sweep of issue 18: the default simulated perception with every error scaled
# by 0 (scale 1 is `main`; docs/perception.md says what the scale multiplies).
perception:
  noise_scale: 0
