"""The predefined room set R = {R_1..R_n} of paper §III-D.

H(target) (eq. 7) is normalised by log(n) over exactly this tuple, so its order and
length are part of the knowledge file format: change them and every H changes.
"""

ROOM_TYPES: tuple[str, ...] = (
    "bathroom",
    "bedroom",
    "kitchen",
    "living room",
    "dining room",
    "office",
    "hallway",
    "laundry room",
    "closet",
    "garage",
)
