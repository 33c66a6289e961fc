"""Object categories the house generator places, and how ProcTHOR's object types map
onto them. Names are lower case with spaces, as the knowledge file and prompts use."""

# The six HM3D ObjectNav target categories.
HM3D_TARGETS: tuple[str, ...] = ("chair", "bed", "potted plant", "toilet", "tv", "couch")

# ProcTHOR object type -> our category. ArmChair folds into "chair" as HM3D does.
PROCTHOR_TO_CATEGORY: dict[str, str] = {
    "Chair": "chair",
    "ArmChair": "chair",
    "Sofa": "couch",
    "Bed": "bed",
    "Toilet": "toilet",
    "Television": "tv",
    "HousePlant": "potted plant",
    "DiningTable": "dining table",
    "CoffeeTable": "coffee table",
    "SideTable": "side table",
    "Desk": "desk",
    "Dresser": "dresser",
    "TVStand": "tv stand",
    "FloorLamp": "floor lamp",
    "ShelvingUnit": "shelving unit",
    "Fridge": "refrigerator",
    "CounterTop": "kitchen counter",
    "Sink": "sink",
    "Stool": "stool",
    "GarbageCan": "trash can",
    "Ottoman": "ottoman",
    "Painting": "picture",
    "Vase": "vase",
    "WashingMachine": "washing machine",
    "ClothesDryer": "clothes dryer",
    "LaundryHamper": "laundry hamper",
    "DogBed": "dog bed",
    "Laptop": "laptop",
    "Microwave": "microwave",
    "Safe": "safe",
}

CATEGORIES: tuple[str, ...] = tuple(sorted(set(PROCTHOR_TO_CATEGORY.values())))
