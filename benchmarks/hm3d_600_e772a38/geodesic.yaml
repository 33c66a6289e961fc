# Issue 14's ablation on the rerun at e772a38: the object cues (eq. 4) spread
# geodesically over the agent's own map instead of the paper's Euclidean Gaussians
# (docs/verification.md, "Object cues spread geodesically"); everything else as `main`.
# The same settings as benchmarks/hm3d_600_0fbf719/geodesic.yaml.
object_cues:
  spread: geodesic
