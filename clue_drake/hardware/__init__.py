"""The robot side: the same navigation systems with hardware ports, over rosbridge, and
offline on a bag (docs/hardware.md)."""
