# Issue 14's ablation on the rerun at 8c42a68: the object cues (eq. 4) spread
# geodesically over the agent's own map instead of the paper's Euclidean Gaussians
# (docs/verification.md, "Object cues spread geodesically"); everything else as `main`.
object_cues:
  spread: geodesic
